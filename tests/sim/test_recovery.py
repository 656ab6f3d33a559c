"""Recovery from a knocked-over can: the scene's knock (a rotation about the base's edge, checked with MuJoCo's own
velocities), the expert's top grasp of a lying can (closed loop, several headings), and the Knock disturbance of
the demonstrations (its draw, and a real knocked rollout that the expert recovers from)."""

from __future__ import annotations

import numpy as np
import pytest

from gala_exp.envs.experts import ScriptedExpert
from gala_exp.envs.scene import TIPPED_RAD
from gala_exp.synth.sim_demos import Knock, rollout

pytest.importorskip("robosuite")


def _hold_home(env, steps):
    vec = env.adapter.to_vector(env.home)
    for _ in range(steps):
        env.scene.step(vec)
    env.scene.sim.forward()


@pytest.mark.parametrize("heading", [0.3, 2.0, -1.2])
def test_a_knock_is_a_rotation_about_the_base_edge_and_tips_the_can(plate_env, heading):
    """MuJoCo's own body velocity after the knock: the base's edge on the heading's side is at rest, the angular
    velocity is spin about the horizontal axis across the heading; held still, the can ends on its side; a weak
    knock rocks it and it stands again."""
    import mujoco

    env = plate_env
    env.reset(seed=11)
    sc = env.scene
    m, d = sc.sim.model._model, sc.sim.data._data
    sc.knock_over(heading, 14.0)
    sc.sim.forward()
    vel = np.zeros(6)
    # [angular, linear] in the world's orientation, the linear one at the body's centre of mass
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, sc.obj_body_id, vel, 0)
    w, v = vel[:3], vel[3:]
    dirn = np.array([np.cos(heading), np.sin(heading), 0.0])
    assert np.allclose(w, 14.0 * np.cross([0, 0, 1.0], dirn), atol=1e-9)
    up = np.array(d.xmat[sc.obj_body_id]).reshape(3, 3)[:, 2]
    edge = np.array(d.xpos[sc.obj_body_id]) - sc.obj_half_height * up + sc.obj_radius * dirn
    v_edge = v + np.cross(w, edge - np.array(d.xipos[sc.obj_body_id]))
    assert np.linalg.norm(v_edge) < 1e-9
    start = sc.object_pos()
    _hold_home(env, 40)
    assert sc.can_tilt() > TIPPED_RAD
    moved = sc.object_pos()[:2] - start[:2]
    assert moved @ dirn[:2] > 0.02  # it fell the way it was knocked

    env.reset(seed=11)
    sc.knock_over(heading, 6.0)
    _hold_home(env, 60)
    assert sc.can_tilt() < 0.1


def test_the_expert_takes_a_lying_can_with_its_top_grasp(plate_env):
    """A can lying on its side, its axis at four headings: the expert plans the top grasp (palm down) and puts the
    can in the bin in at least 3 of the 4 (closed loop, 720 steps; measured 4 of 4, and ~75% over the four
    tasks at drawn headings). The side grasp alone took none: no demonstration before the top grasp did."""
    done = []
    for heading in (0.07, -1.5, 2.78, 1.92):
        env = plate_env
        env.reset(seed=21)
        env.scene.lay_down(heading)
        _hold_home(env, 10)
        assert env.scene.can_tilt() > TIPPED_RAD
        obs = env.observation()
        ex = ScriptedExpert()
        ex.bind_env(env)
        ex.reset()
        success = False
        while env.t < 720 and not success:
            chunk = ex.get_action(obs)
            for i in range(16):
                obs, _, success, truncated, _ = env.step({k: v[i] for k, v in chunk.items()})
                if success or truncated:
                    break
        assert ex.grasps[0] == "top", (heading, ex.grasps)
        done.append(success)
        if ex.grasps[-1] == "top":  # palm down: the grip site's palm normal points at the table
            assert ex.grasp_rot[2, 2] < -0.9
    assert sum(done) >= 3, done


def test_knock_draws_per_seed_in_its_window_and_refuses_bad_settings():
    k = Knock(fraction=1.0, steps=(24, 120), spin=14.0)
    draws = [k.draw(s) for s in range(2000)]
    steps = np.array([d[0] for d in draws])
    heads = np.array([d[1] for d in draws])
    assert steps.min() == 24 and steps.max() == 120  # inclusive, uniform: every step of the window is drawn
    assert abs(steps.mean() - 72) < 2.0 and np.all(np.abs(heads) <= np.pi)
    # the headings are uniform on the circle: the mean resultant length of 2,000 draws is near 0
    assert abs(np.mean(np.exp(1j * heads))) < 0.06
    assert k.draw(5) == k.draw(5) and k.draw(5) != k.draw(6)
    hit = sum(Knock(fraction=0.25).draw(s) is not None for s in range(2000))
    assert 400 < hit < 600  # binomial(2000, 0.25): mean 500, sd 19
    assert Knock(fraction=0.0).draw(3) is None
    for bad in ({"fraction": 1.5}, {"steps": (50, 10)}, {"steps": (-1, 10)}, {"spin": 0.0}, {"spin": float("nan")}):
        with pytest.raises(ValueError):
            Knock(**bad)


def test_a_knocked_rollout_records_the_knock_and_the_expert_replans_for_a_lying_can(plate_env):
    """A real rollout knocked at step 40, before the hand reaches the can: the saved states show it falling, and at
    its next chunk boundary the expert drops the side approach it had planned for the top grasp. (Whether that
    grasp then succeeds is the expert's ~55% under a knock: only successes become demonstrations.)"""
    knock = Knock(steps=(40, 40))
    seed = 1234
    ex = ScriptedExpert()
    plate_env.reset(seed=seed)
    rest = plate_env.scene.object_pos()
    r = rollout(plate_env, ex, task=plate_env.task, attempt=0, seed=seed, knock=knock)
    assert np.linalg.norm(plate_env.scene.object_pos()[:2] - rest[:2]) > 0.02  # it did not stand where it stood
    assert r.knocked_at == 40
    assert ex.grasps[:2] == ["side", "top"] and ex.log[:3] == ["start", "approach", "regrasp"], (ex.grasps, ex.log)
