"""The scripted experts: IK against MuJoCo's own forward kinematics, the Policy interface (bind_env, chunks of
16, clear errors), one full episode through protocol.run_episode in the default suite, several seeds per task in
the slow suite (the positive control; measured rates in experts.py)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

pytest.importorskip("robosuite")
mujoco = pytest.importorskip("mujoco")

from fake_envs import FakeGR1Env

from gala_exp.envs.experts import ArmIK, ScriptedExpert, measure_success
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS
from gala_exp.contracts.rollout import run_episode
from gala_exp.envs.tasks import TASKS


def test_ik_reaches_targets_by_mujoco_forward_kinematics(plate_env):
    env = plate_env
    env.reset(seed=0)
    a = env.adapter
    m = a.model
    qpos = np.array(env.scene.sim.data._data.qpos)
    rng = np.random.default_rng(0)
    for side in ("right", "left"):
        ik = ArmIK(m, side, a.joint_names["waist"], a.joint_names[f"{side}_arm"])
        q0 = np.concatenate([np.zeros(3), env.home[f"action.{side}_arm"]])
        _, r0 = ik.fk(qpos, q0)
        for _ in range(5):  # targets around the table's working volume, the home orientation
            sgn = 1 if side == "left" else -1
            target = np.array([rng.uniform(-0.28, -0.14), sgn * rng.uniform(0.12, 0.28), rng.uniform(0.93, 1.05)])
            q, ep, _ = ik.solve(qpos, target, r0, q0, iters=200)
            assert np.all(q >= ik.lo - 1e-12) and np.all(q <= ik.hi + 1e-12)
            # independent check: a fresh MjData, mj_forward, the site read by name
            d = mujoco.MjData(m)
            d.qpos[:] = qpos
            names = a.joint_names["waist"] + a.joint_names[f"{side}_arm"]
            for n, v in zip(names, q):
                d.qpos[m.joint(n).qposadr[0]] = v
            mujoco.mj_forward(m, d)
            site = d.site(f"gripper0_{side}_grip_site")
            err = np.linalg.norm(site.xpos - target)
            assert err == pytest.approx(ep, abs=1e-6)  # the solver's own error is MuJoCo's
            # the weak pull towards the rest posture trades a few mm (the DLS fixed point), never more than 8
            assert err < 8e-3, (side, target, ep)
            assert np.abs(site.xmat.reshape(3, 3) - r0).max() < 5e-2


def test_policy_interface_and_errors(plate_env):
    ex = ScriptedExpert()
    assert pickle.loads(pickle.dumps(ex)).horizon == 16  # picklable before it is bound (evaluate's workers)
    cfg = ex.get_modality_config()
    assert cfg["action"]["modality_keys"] == [f"action.{p}" for p in GR1_BODY_PARTS]
    with pytest.raises(RuntimeError, match="bind_env"):
        ex.get_action({})
    with pytest.raises(TypeError, match="GR1TabletopEnv"):
        ex.bind_env(FakeGR1Env())
    ex.bind_env(plate_env)
    obs, _ = plate_env.reset(seed=0)
    ex.reset(seed=0)
    chunk = ex.get_action(obs)
    assert {k: v.shape for k, v in chunk.items()} == {f"action.{p}": (16, d) for p, d in GR1_BODY_PARTS.items()}
    assert all(v.dtype == np.float32 and np.all(np.isfinite(v)) for v in chunk.values())
    for p, (lo, hi) in plate_env.adapter.limits.items():  # every target is a commandable joint value
        assert np.all(chunk[f"action.{p}"] >= lo - 1e-6) and np.all(chunk[f"action.{p}"] <= hi + 1e-6), p


def test_one_expert_episode_through_the_protocol(plate_env):
    """run_episode binds the expert to the env (bind_env before reset) and App. C's loop runs it to success."""
    ex = ScriptedExpert()
    rec, _ = run_episode(plate_env, ex, task=plate_env.task, episode=0, seed=0, max_steps=720)
    assert ex.env is plate_env
    # the bound holds in every case; the episode ends with the chunk (a multiple of 16) or at the success step
    assert rec.success and rec.steps < 400, (rec.success, rec.steps)
    assert rec.steps % 16 == 0 or rec.success_step == rec.steps, (rec.steps, rec.success_step)
    assert rec.success_step is not None and rec.success_step <= rec.steps


@pytest.mark.slow
@pytest.mark.parametrize("task", list(TASKS))
def test_expert_succeeds_on_several_seeds(task):
    """Positive control: 3 episodes per task, all successes (measured over 10: see experts.SUCCESS_RATES)."""
    r = measure_success(task, range(3))
    assert r["successes"] == 3, r
