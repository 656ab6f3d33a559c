"""`python run.py experiment=serve_policy` through the real Hydra config, served on an ephemeral port, with the
evaluator as its client on loopback; `kill` ends the task, which records its request counts in metrics.json."""

from __future__ import annotations

import json
import threading
import time

from fake_envs import FakeEnvFactory

from gala_exp.eval.rollout import evaluate
from gala_exp.policies.server import PolicyClient
from gala_testing import compose_config


def test_serve_policy_experiment_with_the_evaluator_as_client(tmp_path):
    ready = tmp_path / "ready"
    cfg = compose_config(["experiment=serve_policy", "server.port=0", f"server.ready_file={ready}"],
                         tmp_path=tmp_path)
    assert cfg.server.host == "127.0.0.1" and cfg.policy._target_.endswith("RandomPolicy")
    assert compose_config(["experiment=serve_policy"], tmp_path=tmp_path).server.port == 5555  # GR00T's default

    from gala_exp.tasks import main

    result = {}
    thread = threading.Thread(target=lambda: result.update(main(cfg)), daemon=True)
    thread.start()
    deadline = time.time() + 60
    while not ready.exists() and time.time() < deadline:
        time.sleep(0.05)
    port = int(ready.read_text().rsplit(":", 1)[1])
    client = PolicyClient(port=port, timeout_ms=10000)
    m = evaluate(client, ["a", "b"], episodes=2, max_steps=48, seed=0, env_factory=FakeEnvFactory(success_step=40),
                 out_dir=tmp_path / "eval", progress=False, videos_per_task=0)
    assert m["episodes"] == 4 and m["success_rate_mean"] == 1.0  # success at step 40 <= 48, whatever the actions
    client.kill_server()
    client.close()
    thread.join(30)
    # per episode: reset + 3 chunks; the ping that records what is served; then kill
    assert not thread.is_alive() and result["errors"] == 0 and result["requests"] == 4 * (1 + 3) + 1 + 1
    rec = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rec["status"] == "ok" and rec["metrics"]["requests"] == result["requests"]
