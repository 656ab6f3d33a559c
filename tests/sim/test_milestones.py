"""How far an episode got (`GR1TabletopEnv.episode_milestones`, the evaluator's failures.{md,csv}): the scripted
expert's episodes pass the stages in order (touched, lifted, in the receptacle, the lid closed, then success), a
policy that holds still reaches none, and the tilt and lift tests agree with states set by hand (a can turned by a
known angle, raised by a known height)."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("robosuite")

from gala_exp.contracts.rollout import run_episode
from gala_exp.envs.experts import ScriptedExpert
from gala_exp.envs.scene import LIFT_M
from gala_exp.policies.base import ConstantPolicy
from gala_exp.eval.rollout import FAILURE_STAGES, failure_modes, failure_stage, write_failure_modes


def _in_order(ms: dict, names: list[str], last: int) -> None:
    steps = [ms[n] for n in names]
    assert all(s is not None for s in steps), ms
    assert steps == sorted(steps) and steps[-1] <= last, (ms, last)


def test_the_experts_pick_and_place_passes_the_stages_in_order(plate_env):
    rec, _ = run_episode(plate_env, ScriptedExpert(), task=plate_env.task, episode=0, seed=0, max_steps=720)
    ms = rec.milestones
    assert rec.success and ms is not None
    _in_order(ms, ["touched", "lifted", "in_receptacle"], rec.success_step)
    assert ms["touched"] < ms["lifted"]  # the hand closes on the can before it rises
    assert ms["tipped"] is None and ms["tipped_now"] is False and ms["in_receptacle_now"] is True  # (a can on its
    # side in the bin is no knocked-over can)
    assert failure_stage(ms) == FAILURE_STAGES[3]  # (were it a failure: it got as far as the receptacle)


def test_the_lid_task_closes_the_lid_after_the_can_is_in(lid_env):
    rec, _ = run_episode(lid_env, ScriptedExpert(), task=lid_env.task, episode=0, seed=0, max_steps=720)
    ms = rec.milestones
    assert rec.success
    _in_order(ms, ["touched", "lifted", "in_receptacle", "lid_closed"], rec.success_step)
    assert ms["lid_closed"] > ms["in_receptacle"]


def test_holding_still_reaches_no_stage(plate_env):
    hold = ConstantPolicy({k.removeprefix("action."): v for k, v in plate_env.home.items()})  # the home pose
    rec, _ = run_episode(plate_env, hold, task=plate_env.task, episode=1, seed=0, max_steps=48)
    ms = rec.milestones
    assert not rec.success and rec.steps == 48
    assert all(ms[k] is None for k in ("touched", "lifted", "tipped", "in_receptacle")), ms
    assert failure_stage(ms) == "no contact"


@pytest.mark.parametrize("angle", [0.3, math.pi / 2, 2.5])
def test_tilt_and_lift_agree_with_states_set_by_hand(plate_env, angle):
    env = plate_env
    env.reset(seed=3)
    scene = env.scene
    assert scene.can_tilt() < 0.05  # it rests upright
    rest = env._rest_z
    joint = scene.obj.joints[0]
    qpos = np.array(scene.sim.data.get_joint_qpos(joint))
    # turned by `angle` about the world x axis (w, x, y, z), then raised by LIFT_M +- 5 mm
    quat = np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])
    for dz, lifted in ((LIFT_M + 0.005, True), (LIFT_M - 0.005, False)):
        scene.sim.data.set_joint_qpos(joint, np.concatenate([qpos[:2], [rest + dz], quat]))
        scene.sim.forward()
        assert scene.can_tilt() == pytest.approx(angle, abs=1e-6)
        terms = scene.progress_terms(rest)
        assert not terms["in_receptacle"]  # still above the plate
        assert terms["lifted"] is lifted and terms["tipped"] is (angle > math.pi / 4)
    env.reset(seed=3)


def test_failure_modes_count_each_failure_at_its_furthest_stage(tmp_path):
    def rec(task, ep, success, **ms):
        base = {"touched": None, "lifted": None, "tipped": None, "in_receptacle": None}
        return {"task": task, "episode": ep, "success": success, "error": None, "milestones": {**base, **ms}}

    records = [rec("a/T1", 0, True, touched=3, lifted=9, in_receptacle=40),
               rec("a/T1", 1, False),
               rec("a/T1", 2, False, touched=5),
               rec("a/T1", 3, False, touched=5, lifted=20, tipped=30),
               rec("a/T1", 4, False, touched=5, lifted=20, in_receptacle=60, lid_closed=None),
               rec("a/T1", 4, True),  # a second record of episode 4: the first wins
               {"task": "a/T1", "episode": 5, "success": False, "error": "PhysicsUnstableError: x"},
               {"task": "a/T2", "episode": 0, "success": False, "error": None},  # no milestones
               rec("a/T2", 1, False, touched=2, tipped=4)]
    rows = failure_modes(records, ["a/T1", "a/T2"])
    t1, t2 = rows
    assert (t1["n"], t1["failures"], t1["errors"], t1["unknown"], t1["tipped"]) == (6, 5, 1, 0, 1)
    assert [t1[s] for s in FAILURE_STAGES] == [1, 1, 1, 1]
    assert (t2["n"], t2["failures"], t2["unknown"], t2["touched, not lifted"], t2["tipped"]) == (2, 2, 1, 1, 1)
    write_failure_modes(rows, tmp_path)
    text = (tmp_path / "failures.md").read_text()
    assert "| T1 | 6 | 5 | 1 | 1 | 1 | 1 | 1 | 1 | 0 |" in text and "| **all** | 8 | 7 |" in text
    assert (tmp_path / "failures.csv").read_text().splitlines()[0].startswith("task,n,failures,no contact")
