"""`python run.py experiment=eval evaluator=sim_mini policy=...` through the real Hydra config and task entry point,
on fake envs of known success timing (the real embedded suite's env factory is swapped for the fake one): the
task's metrics.json holds the protocol's numbers, the protocol's outputs go to <run>/sim, a served policy is
evaluated the same way, and missing or wrong inputs are clear errors."""

from __future__ import annotations

import json
import threading
import time

import pytest

from gala_testing import compose_config

FAKE_ENV = ["~evaluator.env", "+evaluator.env={_target_: fake_envs.FakeEnvFactory, success_step: 40}",
            "evaluator.tasks=[pnp_a,pnp_b]", "evaluator.episodes=2", "evaluator.max_steps=48", "evaluator.workers=0",
            "evaluator.videos_per_task=0", "evaluator.progress=false"]


def run_eval(tmp_path, overrides):
    from gala_exp.tasks import main

    cfg = compose_config(["experiment=eval", "evaluator=sim_mini", *FAKE_ENV, *overrides], tmp_path=tmp_path)
    metrics = main(cfg)
    return cfg, metrics


def test_sim_mini_config_is_app_c_at_a_small_size(tmp_path):
    cfg = compose_config(["experiment=eval", "evaluator=sim_mini", "policy=random"], tmp_path=tmp_path)
    ev = cfg.evaluator
    assert (ev.max_steps, ev.action_steps, ev.episodes) == (720, 16, 5)
    assert ev.env.max_steps == 720 and ev.env._target_.endswith("SimEnvFactory") and ev.server is None
    assert cfg.policy._target_.endswith("RandomPolicy")


def test_eval_task_runs_the_protocol_on_the_configured_policy(tmp_path):
    cfg, metrics = run_eval(tmp_path, ["policy=random"])
    assert metrics["episodes"] == 4 and metrics["success_rate_mean"] == 1.0  # success at step 40 <= 48
    assert metrics["success_rate/pnp_a"] == 1.0 and metrics["errors"] == 0
    out = tmp_path / "out"
    task_record = json.loads((out / "metrics.json").read_text())
    assert task_record["metrics"]["success_rate_mean"] == 1.0 and "seed" in json.dumps(task_record)
    sim = out / "sim"
    assert (sim / "per_task.md").exists() and (sim / "success.png").exists()
    assert json.loads((sim / "metrics.json").read_text())["metrics"]["episodes"] == 4
    assert len((sim / "episodes.jsonl").read_text().splitlines()) == 4


def test_a_late_success_is_not_counted(tmp_path):
    _, metrics = run_eval(tmp_path, ["policy=constant", "evaluator.max_steps=32"])  # success at 40 > 32 steps
    assert metrics["success_rate_mean"] == 0.0 and metrics["episodes"] == 4


def test_missing_policy_and_a_stage1_model_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="needs a policy: pass policy=scripted"):
        run_eval(tmp_path / "a", [])
    with pytest.raises(ValueError, match="is a stage-1 model"):
        run_eval(tmp_path / "b", ["policy=random", "zoo=gala.mini"])


def test_a_served_policy_is_evaluated_through_the_client(tmp_path):
    from gala_exp.tasks import main

    ready = tmp_path / "ready"
    serve_cfg = compose_config(["experiment=serve_policy", "server.port=0", f"server.ready_file={ready}"],
                               tmp_path=tmp_path / "server")
    result = {}
    thread = threading.Thread(target=lambda: result.update(main(serve_cfg)), daemon=True)
    thread.start()
    deadline = time.time() + 60
    while not ready.exists() and time.time() < deadline:
        time.sleep(0.05)
    port = int(ready.read_text().rsplit(":", 1)[1])
    try:
        _, metrics = run_eval(tmp_path / "client", [f"evaluator.server={{port: {port}, timeout_ms: 10000}}"])
    finally:
        from gala_exp.policies.server import PolicyClient

        client = PolicyClient(port=port, timeout_ms=10000)
        client.kill_server()
        client.close()
        thread.join(30)
    assert metrics["episodes"] == 4 and metrics["success_rate_mean"] == 1.0
    # per episode: one reset and 3 chunks of 16 for 48 steps; plus the ping that asks what is served, and the kill
    assert result["errors"] == 0 and result["requests"] == 4 * (1 + 3) + 1 + 1


def test_the_scripted_expert_is_never_served(tmp_path):
    from gala_exp.tasks.serve import serve_task

    cfg = compose_config(["experiment=serve_policy", "policy=scripted", "server.port=0"], tmp_path=tmp_path)
    with pytest.raises(ValueError, match="in-process only and cannot be served"):
        serve_task(cfg)


def test_eval_config_records_what_was_evaluated_with_which_versions(tmp_path):
    """eval_config.json names the policy (here a served one: address, envelope and what the server says it
    serves), the protocol, the package versions and the git commit; a resumed directory refuses another model."""
    from gala_exp.eval.rollout import evaluate
    from gala_exp.policies.base import ConstantPolicy
    from gala_exp.policies.server import PolicyClient, PolicyServer

    from fake_envs import FakeEnvFactory

    server = PolicyServer(ConstantPolicy(), port=0)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_ms": 10}, daemon=True)
    thread.start()
    kw = dict(tasks=["pnp_a"], episodes=1, max_steps=16, env_factory=FakeEnvFactory(success_step=4),
              out_dir=tmp_path / "ev", videos_per_task=0, progress=False)
    try:
        client = PolicyClient(port=server.port, timeout_ms=10000, gr00t_envelope="main")
        evaluate(client, **kw)
        client.close()
    finally:
        server.stop()
        thread.join(5)
    rec = json.loads((tmp_path / "ev" / "eval_config.json").read_text())
    assert rec["policy"]["served_at"] == f"tcp://127.0.0.1:{server.port}" and rec["policy"]["envelope"] == "main"
    assert rec["policy"]["server_policy"]["class"].endswith("ConstantPolicy")
    assert rec["protocol"] == {"seed": 0, "max_steps": 16, "action_steps": 16} and rec["episodes"] == 1
    import numpy

    assert rec["versions"]["numpy"] == numpy.__version__ and "python" in rec["versions"]
    assert rec["git_sha"] is None or len(rec["git_sha"].split("-")[0]) == 40
    # a different model into the same directory is refused, not mixed in
    evaluate(ConstantPolicy(), **kw, identity={"checkpoint": "a.ckpt", "sha256": "a" * 64})
    with pytest.raises(ValueError, match="another policy"):
        evaluate(ConstantPolicy(), **kw, identity={"checkpoint": "b.ckpt", "sha256": "b" * 64})
    # the same checkpoint file's other weights (an averaged run's current_model_state) are another policy too
    with pytest.raises(ValueError, match="another policy"):
        evaluate(ConstantPolicy(), **kw, identity={"checkpoint": "a.ckpt", "sha256": "a" * 64,
                                                   "weights": "current_model_state"})
    # and so is the same weights' sampling from another initial-noise scale
    with pytest.raises(ValueError, match="another policy"):
        evaluate(ConstantPolicy(), **kw, identity={"checkpoint": "a.ckpt", "sha256": "a" * 64, "noise_scale": 0.0})


def test_a_checkpoints_sampling_options_reach_the_policy_and_bad_keys_are_refused(tmp_path, monkeypatch):
    """experiment=eval ckpt_path=<stage-2> passes ckpt_inference (num_steps, noise_scale) to every worker's
    VLAPolicy and records it; an unknown key is a clear error before any episode runs."""
    from gala_exp.tasks import eval as eval_task
    from gala_testing import compose_config

    released = tmp_path / "released"
    released.mkdir()  # a released-layout directory is a VLA by construction (no loading before the policy)
    seen = {}

    def fake_evaluator(policy=None, out_dir=None, identity=None):
        seen.update(policy=policy, identity=identity)
        return {"success_rate": 0.0}

    cfg = compose_config(["experiment=eval", "evaluator=sim_mini", f"ckpt_path={released}",
                          "ckpt_inference.noise_scale=0", "ckpt_inference.num_steps=8"], tmp_path=tmp_path)
    monkeypatch.setattr(eval_task.hydra.utils, "instantiate",
                        lambda *a, **k: type("E", (), {"policy_from_server": lambda self: None,
                                                       "__call__": lambda self, **kw: fake_evaluator(**kw),
                                                       "name": "sim"})())
    eval_task.evaluate_policy(cfg)
    assert seen["policy"].keywords["noise_scale"] == 0.0 and seen["policy"].keywords["num_steps"] == 8
    assert seen["identity"]["noise_scale"] == 0.0 and seen["identity"]["num_steps"] == 8
    assert "noise_scale=0.0" in seen["identity"]["label"]
    cfg = compose_config(["experiment=eval", "evaluator=sim_mini", f"ckpt_path={released}",
                          "+ckpt_inference.temperature=0.5"], tmp_path=tmp_path)
    with pytest.raises(ValueError, match="unknown keys \\['temperature'\\]"):
        eval_task.evaluate_policy(cfg)


def test_an_evaluation_records_the_models_own_sampling_when_none_is_given(tmp_path, monkeypatch):
    """Without ckpt_inference, the recorded noise scale is what the model's config says (its action head's
    inference_noise_scale), so a model whose recipe samples from x_0 = 0 is recorded as such."""
    import json

    from gala_exp.tasks import eval as eval_task
    from gala_testing import compose_config

    released = tmp_path / "released"
    released.mkdir()
    (released / "config.json").write_text(json.dumps({"action_head_cfg": {"inference_noise_scale": 0.0,
                                                                           "num_inference_timesteps": 6}}))
    seen = {}
    monkeypatch.setattr(eval_task.hydra.utils, "instantiate",
                        lambda *a, **k: type("E", (), {"policy_from_server": lambda self: None,
                                                       "__call__": lambda self, **kw: seen.update(kw) or {},
                                                       "name": "sim"})())
    eval_task.evaluate_policy(compose_config(["experiment=eval", "evaluator=sim_mini", f"ckpt_path={released}"],
                                             tmp_path=tmp_path))
    assert seen["identity"]["noise_scale"] == 0.0 and seen["identity"]["num_steps"] is None  # None: the head's 6
    assert seen["policy"].keywords["noise_scale"] is None  # the worker's policy reads it from the model itself
