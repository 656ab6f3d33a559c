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
    assert ev.tasks == list(TASKS)[:4] and ev.episodes == 5 and ev.max_steps == 720  # the tasks stage 2 trains on
    assert ev.action_steps == 16 and ev.videos_per_task == 1 and ev.seed == cfg.seed
    factory = ev.env
    assert type(factory).__name__ == "SimEnvFactory" and factory.image_size == 128 and factory.max_steps == 720
    assert list(factory.tasks) == list(TASKS)
    policy = instantiate(cfg.policy)
    assert type(policy).__name__ == "ScriptedExpert" and policy.horizon == 16 and hasattr(policy, "bind_env")


def test_sim_mini_is_the_stage2_tasks_and_sim_suite_every_task(tmp_path):
    """sim_mini evaluates what data=sim_demos trains on (one source per task); sim_suite is sim_mini on all six."""
    stage2 = compose_config(["experiment=stage2_dart"], tmp_path=tmp_path)
    mini = instantiate(compose(tmp_path).evaluator)
    assert ["gala_sim/" + name for name in stage2.data.sources] == mini.tasks
    cfg = compose_config(["experiment=eval", "evaluator=sim_suite", "policy=scripted"], tmp_path=tmp_path)
    suite = instantiate(cfg.evaluator)
    assert suite.name == "sim_suite" and suite.tasks == list(TASKS) and len(TASKS) == 6
    assert {k: v for k, v in vars(suite).items() if k not in ("tasks", "name", "env")} == {
        k: v for k, v in vars(mini).items() if k not in ("tasks", "name", "env")}  # the same protocol


@pytest.mark.slow
def test_sim_mini_runs_the_expert_end_to_end(tmp_path):
    pytest.importorskip("robosuite")
    cfg = compose(tmp_path, ["evaluator.tasks=[gala_sim/PnPCanFromPlateToBin]", "evaluator.episodes=1",
                             "evaluator.env.image_size=64", "evaluator.progress=false", "evaluator.workers=0"])
    metrics = instantiate(cfg.evaluator)(policy=instantiate(cfg.policy), out_dir=tmp_path / "eval")
    assert metrics["success_rate/PnPCanFromPlateToBin"] == 1.0 and metrics["errors"] == 0
    rec = json.loads((tmp_path / "eval" / "sim" / "episodes.jsonl").read_text().splitlines()[0])
    assert rec["success"] and rec["video"].endswith(".mp4")
