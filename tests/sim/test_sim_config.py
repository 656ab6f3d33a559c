"""conf/evaluator/sim_mini.yaml and conf/policy/scripted.yaml compose and instantiate into App. C's evaluate with
the embedded env factory and the scripted expert; the slow test runs it for one episode end to end."""

from __future__ import annotations

import json

import pytest
from hydra.utils import instantiate

from gala_exp.eval.simulation import SimEvaluator
from gala_exp.envs.tasks import TASKS
from gala_testing import compose_config


def compose(tmp_path, extra=()):
    return compose_config(["experiment=eval", "evaluator=sim_mini", "policy=scripted", *extra], tmp_path=tmp_path)


def test_sim_mini_and_scripted_compose(tmp_path):
    cfg = compose(tmp_path)
    ev = instantiate(cfg.evaluator)
    assert isinstance(ev, SimEvaluator)
    assert ev.tasks == list(TASKS) and ev.episodes == 5 and ev.max_steps == 720
    assert ev.action_steps == 16 and ev.videos_per_task == 1 and ev.seed == cfg.seed
    factory = ev.env
    assert type(factory).__name__ == "SimEnvFactory" and factory.image_size == 128 and factory.max_steps == 720
    assert list(factory.tasks) == list(TASKS)
    policy = instantiate(cfg.policy)
    assert type(policy).__name__ == "ScriptedExpert" and policy.horizon == 16 and hasattr(policy, "bind_env")


@pytest.mark.slow
def test_sim_mini_runs_the_expert_end_to_end(tmp_path):
    pytest.importorskip("robosuite")
    cfg = compose(tmp_path, ["evaluator.tasks=[gala_sim/PnPCanFromPlateToBin]", "evaluator.episodes=1",
                             "evaluator.env.image_size=64", "evaluator.progress=false", "evaluator.workers=0"])
    metrics = instantiate(cfg.evaluator)(policy=instantiate(cfg.policy), out_dir=tmp_path / "eval")
    assert metrics["success_rate/PnPCanFromPlateToBin"] == 1.0 and metrics["errors"] == 0
    rec = json.loads((tmp_path / "eval" / "sim" / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["success"] and rec["video"].endswith(".mp4")
