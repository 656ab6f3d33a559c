"""The suite's fast control step (`TabletopScene.step` with fast_control) against robosuite's own `step`, the
reference: the same actions from the same reset give the same MuJoCo state — time, joint positions and velocities,
actuator commands — bit for bit after every control step, after a reset (which rebuilds robosuite's controllers),
over a whole scripted-expert episode (grasp, carry,
release: the hands' commands and contacts included) and over random joint targets with the actuators' range
narrowed so that the torques clip (GR-1's own range, +-20,000, is never reached)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from gala_exp.envs.experts import ScriptedExpert
from gala_exp.envs.gr1_tabletop import GR1TabletopEnv

TASK = "gala_sim/PnPCanToBoxClose"  # the longest episode, and the lid's hinge besides the can


@pytest.fixture(scope="module")
def reference_env():
    env = GR1TabletopEnv(TASK, render=False, fast_control=False)
    yield env
    env.close()


def _state(env) -> np.ndarray:
    d = env.scene.sim.data
    return np.concatenate([[d.time], d.qpos, d.qvel, d.ctrl])


def _expert_actions(env, seed: int) -> list[dict]:
    """The scripted expert's actions of one episode on ``env`` (it reads the env's state, so it runs there)."""
    actions: list[dict] = []
    expert = ScriptedExpert()
    expert.bind_env(env)
    obs, _ = env.reset(seed=seed)
    expert.reset(seed=seed)
    done = False
    while not done and len(actions) < 720:
        chunk = expert.get_action(obs)
        for i in range(16):
            a = {k: np.asarray(v[i]) for k, v in chunk.items()}
            actions.append(a)
            obs, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                done = True
                break
    return actions


def test_the_fast_step_reproduces_robosuites_step_bit_for_bit(lid_env, reference_env):
    assert lid_env.scene.fast_control and not reference_env.scene.fast_control
    actions = _expert_actions(reference_env, seed=5)
    assert len(actions) > 300  # a whole episode: grasp, carry, drop, the lid
    # random targets within the joint limits (arms and hands far from the current pose: torques clip)
    rng = np.random.default_rng(0)
    lows = {k: np.asarray(sp.low, np.float64) for k, sp in lid_env.action_space.spaces.items()}
    highs = {k: np.asarray(sp.high, np.float64) for k, sp in lid_env.action_space.spaces.items()}
    random = [{k: rng.uniform(lows[k], highs[k]) for k in lows} for _ in range(40)]
    for env in (lid_env, reference_env):
        env.reset(seed=5)
    assert np.array_equal(_state(lid_env), _state(reference_env))
    # a second episode first: robosuite's reset builds new controllers, and the fast step must follow them
    for a in actions[:120]:
        for env in (lid_env, reference_env):
            env.step(a)
    assert lid_env.scene._jp_parts is not None
    for env in (lid_env, reference_env):
        env.reset(seed=5)
    assert np.array_equal(_state(lid_env), _state(reference_env))
    successes, clipped = [], []
    ranges = [env.scene.sim.model.actuator_ctrlrange for env in (lid_env, reference_env)]
    saved = [r.copy() for r in ranges]
    acts = np.concatenate([np.asarray(part[1]) for part in lid_env.scene._joint_position_parts()])
    try:
        for t, a in enumerate(actions + random):
            if t == len(actions):  # the random segment: a range the torques exceed
                for r in ranges:
                    r[acts] = np.array([-40.0, 40.0])
                lid_env.scene._jp_parts = None  # the fast step re-reads the range
            outs = []
            for env in (lid_env, reference_env):
                if env._ended:
                    env._ended = False  # step past the episode's end: the physics goes on the same way
                outs.append(env.step(a))
            fast, ref = _state(lid_env), _state(reference_env)
            assert np.array_equal(fast, ref), f"step {t + 1}: max difference {np.abs(fast - ref).max():.3g}"
            assert outs[0][1] == outs[1][1]
            successes.append(outs[0][1])
            clipped.append(np.isclose(np.abs(lid_env.scene.sim.data.ctrl[acts]), 40.0).sum())
    finally:
        for r, old in zip(ranges, saved):
            r[:] = old
        lid_env.scene._jp_parts = None
    assert any(successes[:len(actions)])  # the expert's episode succeeded on both
    assert max(clipped[len(actions):]) > 0  # torques clipped in the random segment


def test_a_controller_the_fast_step_does_not_implement_is_refused(lid_env):
    c = lid_env.scene.robots[0].composite_controller.part_controllers["head"]
    lid_env.scene._jp_parts = None
    c.input_type = "delta"
    try:
        with pytest.raises(RuntimeError, match="head controller is not an absolute"):
            lid_env.scene._joint_position_parts()
    finally:
        c.input_type = "absolute"
        lid_env.scene._jp_parts = None
