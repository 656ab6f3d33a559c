"""conf/evaluator/sim_mini.yaml and conf/policy/scripted.yaml compose and instantiate into App. C's evaluate with
the embedded env factory and the scripted expert; the slow test runs it for one episode end to end."""

from __future__ import annotations

import functools
import json

import pytest
from hydra.utils import instantiate

from gala_exp.eval.sim.protocol import evaluate
from gala_exp.eval.sim.tasks import TASKS
from gala_testing import compose_config


def compose(tmp_path, extra=()):
    return compose_config(["experiment=eval", "evaluator=sim_mini", "+policy=scripted", *extra], tmp_path=tmp_path)


def test_sim_mini_and_scripted_compose(tmp_path):
    cfg = compose(tmp_path)
    ev = instantiate(cfg.evaluator)
    assert isinstance(ev, functools.partial) and ev.func is evaluate
    kw = ev.keywords
    assert list(kw["tasks"]) == list(TASKS) and kw["episodes"] == 5 and kw["max_steps"] == 720
    assert kw["action_steps"] == 16 and kw["videos_per_task"] == 1 and kw["seed"] == cfg.seed
    factory = kw["env_factory"]
    assert type(factory).__name__ == "SimEnvFactory" and factory.image_size == 128 and factory.max_steps == 720
    policy = instantiate(cfg.policy)
    assert type(policy).__name__ == "ScriptedExpert" and policy.horizon == 16 and hasattr(policy, "bind_env")


@pytest.mark.slow
def test_sim_mini_runs_the_expert_end_to_end(tmp_path):
    pytest.importorskip("robosuite")
    cfg = compose(tmp_path, ["evaluator.tasks=[gala_sim/PnPCanFromPlateToBin]", "evaluator.episodes=1",
                             "evaluator.env_factory.image_size=64", "evaluator.progress=false"])
    metrics = instantiate(cfg.evaluator)(instantiate(cfg.policy), out_dir=tmp_path / "eval")
    assert metrics["success_rate/PnPCanFromPlateToBin"] == 1.0 and metrics["errors"] == 0
    rec = json.loads((tmp_path / "eval" / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["success"] and rec["video"].endswith(".mp4")
