"""The GR-1 action adapter against MuJoCo's own compiled model and robosuite's own controllers: the 32-d layout,
the hands' radians <-> [-1, 1] commands (ctrlranges read from the model), a round trip, and joint targets commanded
through the adapter reaching MuJoCo's joint qpos (read by joint name, independently of the adapter)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("robosuite")
mujoco = pytest.importorskip("mujoco")

from gala_exp.envs.adapter import STATE_44, state_44
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS

ARM = ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow_pitch", "wrist_yaw", "wrist_roll", "wrist_pitch"]
FINGERS = ["pinky_proximal", "ring_proximal", "middle_proximal", "index_proximal", "thumb_proximal_pitch",
           "thumb_proximal_yaw"]


def qpos_by_name(model, data, name):
    return float(data.qpos[model.joint(name).qposadr[0]])


def test_layout_and_ranges_from_the_model(plate_env):
    a, m = plate_env.adapter, plate_env.adapter.model
    # robosuite's 32-d action: right arm, left arm, torso, head, right hand, left hand (docs/design.md §14)
    assert {p: (s.start, s.stop) for p, s in a.slices.items()} == {
        "right_arm": (0, 7), "left_arm": (7, 14), "waist": (14, 17), "head": (17, 20), "right_hand": (20, 26),
        "left_hand": (26, 32)}
    assert plate_env.scene.action_dim == 32
    assert a.joint_names["right_arm"] == [f"robot0_r_{j}" for j in ARM]
    assert a.joint_names["left_arm"] == [f"robot0_l_{j}" for j in ARM]
    assert a.joint_names["waist"] == ["robot0_torso_waist_yaw", "robot0_torso_waist_pitch", "robot0_torso_waist_roll"]
    for side, p in (("right", "R"), ("left", "L")):
        assert a.joint_names[f"{side}_hand"] == [f"gripper0_{side}_{p}_{f}_joint" for f in FINGERS]
        lo, hi = a.hand_range[side]
        for k, joint in enumerate(a.joint_names[f"{side}_hand"]):
            jid = m.joint(joint).id
            act = [i for i in range(m.nu) if m.actuator_trnid[i, 0] == jid]  # the actuator driving this joint
            assert len(act) == 1
            assert (lo[k], hi[k]) == tuple(m.actuator_ctrlrange[act[0]])
            np.testing.assert_allclose(m.jnt_range[jid], m.actuator_ctrlrange[act[0]])  # the joint can reach it
    np.testing.assert_allclose(a.hand_range["right"][1], [1.57, 1.57, 1.57, 1.57, 1.22, 1.74])  # fourier_*_hand.xml


def test_hand_radians_command_round_trip(plate_env):
    a = plate_env.adapter
    rng = np.random.default_rng(0)
    for side in ("right", "left"):
        lo, hi = a.hand_range[side]
        q = rng.uniform(lo, hi, size=(100, 6))
        c = np.stack([a.hand_to_command(side, x) for x in q])
        assert np.all(np.abs(c) <= 1.0)
        back = np.stack([a.command_to_hand(side, x) for x in c])
        np.testing.assert_allclose(back, q, atol=1e-12)
        np.testing.assert_allclose(a.hand_to_command(side, lo), -1.0)  # open
        np.testing.assert_allclose(a.hand_to_command(side, hi), 1.0)  # closed
        np.testing.assert_allclose(a.hand_to_command(side, hi + 0.5), 1.0)  # unreachable: clipped as robosuite does
    vec = a.to_vector({k: np.asarray(v) for k, v in plate_env.home.items()})
    back = a.from_vector(vec)
    for k, v in plate_env.home.items():
        np.testing.assert_allclose(back[k], v, atol=1e-12)


def test_commanded_targets_reach_mujoco_qpos(plate_env):
    env = plate_env
    m, d = env.adapter.model, env.scene.sim.data._data
    env.reset(seed=0)
    target = {k: np.array(v, float) for k, v in env.home.items()}
    target["action.right_arm"] += [-0.3, -0.2, 0.2, 0.4, 0.3, -0.2, 0.1]
    target["action.left_arm"] += [-0.2, 0.25, -0.1, 0.3, -0.2, 0.2, -0.1]
    target["action.waist"] = np.array([0.1, 0.15, -0.05])
    target["action.right_hand"] = np.array([0.4, 0.6, 0.8, 1.0, 0.5, 1.2])
    target["action.left_hand"] = np.array([1.2, 1.0, 0.3, 0.2, 0.9, 0.4])
    for _ in range(40):
        env.step(target)
    # robosuite's grip controller wrote each driving actuator's ctrl = the radians asked (its bias + weight * c)
    for side in ("right", "left"):
        for k, joint in enumerate(env.adapter.joint_names[f"{side}_hand"]):
            act = next(i for i in range(m.nu) if m.actuator_trnid[i, 0] == m.joint(joint).id)
            assert d.ctrl[act] == pytest.approx(target[f"action.{side}_hand"][k], abs=1e-9)
    for part in ("right_arm", "left_arm", "waist"):
        names = {"right_arm": [f"robot0_r_{j}" for j in ARM], "left_arm": [f"robot0_l_{j}" for j in ARM],
                 "waist": ["robot0_torso_waist_yaw", "robot0_torso_waist_pitch", "robot0_torso_waist_roll"]}[part]
        got = np.array([qpos_by_name(m, d, n) for n in names])
        np.testing.assert_allclose(got, target[f"action.{part}"], atol=3e-3, err_msg=part)
    for side, p in (("right", "R"), ("left", "L")):
        got = np.array([qpos_by_name(m, d, f"gripper0_{side}_{p}_{f}_joint") for f in FINGERS])
        # the hands' position actuators are weak (kp 2, thumb yaw 4) and uncompensated: the fingers settle within
        # 0.06 rad, the right thumb's yaw sags ~0.2 rad under gravity (measured; the ctrl itself is exact, above)
        np.testing.assert_allclose(got[:4], target[f"action.{side}_hand"][:4], atol=0.06, err_msg=side)
        np.testing.assert_allclose(got[4:], target[f"action.{side}_hand"][4:], atol=0.3, err_msg=side)
    head = [qpos_by_name(m, d, n) for n in ("robot0_head_yaw", "robot0_head_roll", "robot0_head_pitch")]
    np.testing.assert_allclose(head, env.adapter.head_target, atol=2e-3)  # held still at its fixed target
    obs = env._obs()
    raw = env.adapter.read_state(d)
    for part in GR1_BODY_PARTS:  # float32 as RoboCasa sends them; the values are the simulator's, rounded
        assert obs[f"state.{part}"].dtype == np.float32 and raw[f"state.{part}"].dtype == np.float64
        np.testing.assert_array_equal(obs[f"state.{part}"], raw[f"state.{part}"].astype(np.float32))


@pytest.mark.parametrize("bad, match", [
    ({"action.left_arm": None}, "missing action key 'action.left_arm'"),
    ({"action.waist": np.zeros(4)}, r"action.waist: expected shape \(3,\)"),
    ({"action.right_hand": np.full(6, np.nan)}, "action.right_hand: non-finite"),
    ({"action.head": np.zeros(3)}, "unknown action keys"),
])
def test_bad_actions_are_refused_by_name(plate_env, bad, match):
    action = {k: np.array(v) for k, v in plate_env.home.items()}
    for k, v in bad.items():
        if v is None:
            del action[k]
        else:
            action[k] = v
    with pytest.raises(ValueError, match=match):
        plate_env.adapter.to_vector(action)
    with pytest.raises(ValueError, match="dict"):
        plate_env.adapter.to_vector(np.zeros(32))


def test_state_44_matches_robocasa_modality():
    from gala_testing import REFERENCE

    meta = REFERENCE / "gr1_tabletop_v2.0_meta"
    ref = json.loads((meta / "modality.json").read_text())["state"]
    assert {k: (v["start"], v["end"]) for k, v in ref.items()} == STATE_44
    obs = {f"state.{p}": np.arange(d, dtype=float) + 10 * (i + 1) for i, (p, d) in enumerate(GR1_BODY_PARTS.items())}
    s = state_44(obs, neck=[0.1, 0.2, 0.3])
    assert s.shape == (44,) and s.dtype == np.float64
    for p in GR1_BODY_PARTS:
        np.testing.assert_array_equal(s[ref[p]["start"]:ref[p]["end"]], obs[f"state.{p}"])
    np.testing.assert_array_equal(s[19:22], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(s[13:19], 0.0)
    np.testing.assert_array_equal(s[35:41], 0.0)
    with pytest.raises(ValueError, match="state.waist"):
        state_44({k: v for k, v in obs.items() if k != "state.waist"})
    with pytest.raises(ValueError, match=r"state.left_arm must have shape \(7,\)"):
        state_44({**obs, "state.left_arm": np.zeros(6)})
