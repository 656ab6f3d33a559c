"""Wrist poses by arm FK (`embodiments.arms`) against MuJoCo's own kinematics of the scenes the mini corpus renders.

The reference is independent of `WristChain`'s torch FK: the mini corpus's scene (robosuite's composition, posed by
qpos + `mj_kinematics`), whose `data.xpos` / `data.xmat` of the hand's root body, relative to the robot's base
body, is what the rendered images show.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gala_exp import embodiments

pytest.importorskip("robosuite")
pytest.importorskip("mujoco")


def _relative(scene, base: str, body: str) -> np.ndarray:
    pb, Rb = scene.body_pose(base)
    pw, Rw = scene.body_pose(body)
    T = np.eye(4)
    T[:3, :3] = Rb.T @ Rw
    T[:3, 3] = Rb.T @ (pw - pb)
    return T


def _random_q(scene, role: str, rng, n: int) -> np.ndarray:
    lim = np.array([scene.model.joint(j).range for j in scene.joints[role]])
    return rng.uniform(lim[:, 0], lim[:, 1], size=(n, len(lim)))


def _check(emb, state: torch.Tensor, side: str, expect: list[np.ndarray]) -> None:
    R, p = emb.arm_wrist_pose(state)[side]
    for i, T in enumerate(expect):
        np.testing.assert_allclose(R[i].numpy(), T[:3, :3], atol=1e-9)
        np.testing.assert_allclose(p[i].numpy(), T[:3, 3], atol=1e-9)


def test_robotiq_wrist_pose_by_fk_matches_mujoco_on_the_mini_corpus_scene():
    from gala_exp.synth.mini.scenes import robotiq_scene

    scene = robotiq_scene((16, 16))
    emb = embodiments.get("robotiq_2f85")
    qs = _random_q(scene, "arm", np.random.default_rng(0), 6)
    expect = []
    for q in qs:
        scene.set_joints("arm", q)
        scene.forward()
        expect.append(_relative(scene, "robot0_base", scene.roots["right"]))
    state = torch.zeros(len(qs), 8, dtype=torch.float64)
    state[:, :7] = torch.from_numpy(qs)
    _check(emb, state, "right", expect)
    # the wrist body is the gripper's root frame, the frame its clouds and keypoints are in
    assert scene.roots["right"] == scene.prefixes["right"] + emb.end_effector("right").root_link
    assert emb.wrist_pose_source(8) == "arm"


def test_gr1_wrist_poses_by_fk_match_mujoco_on_the_mini_corpus_scene():
    from gala_exp.synth.mini.scenes import gr1_scene
    from gala_exp.synth.mini.sources.gr1 import GR1

    scene = gr1_scene((16, 16))
    emb = embodiments.get("gr1_fourier")
    rng = np.random.default_rng(1)
    n = 5
    qs = {side: _random_q(scene, f"{side}_arm", rng, n) for side in ("left", "right")}
    expect = {"left": [], "right": []}
    for i in range(n):
        for side in ("left", "right"):
            scene.set_joints(f"{side}_arm", qs[side][i])
        scene.forward()
        for side in ("left", "right"):
            expect[side].append(_relative(scene, "robot0_base", scene.roots[side]))
    state = torch.zeros(n, 44, dtype=torch.float64)
    for side in ("left", "right"):
        a, b = GR1.GROUPS[f"{side}_arm"]
        state[:, a:b] = torch.from_numpy(qs[side])
    for side in ("left", "right"):
        _check(emb, state, side, expect[side])
        assert scene.roots[side] == scene.prefixes[side] + emb.end_effector(side).root_link


def test_panda_gripper_wrist_pose_by_fk_matches_mujoco():
    import mujoco

    from gala_exp.embodiments.arms import panda_arm_xml

    xml, wrist = panda_arm_xml("panda")
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    emb = embodiments.get("panda_gripper")
    rng = np.random.default_rng(2)
    joints = [f"robot0_joint{i}" for i in range(1, 8)]
    lim = np.array([m.joint(j).range for j in joints])
    qs = rng.uniform(lim[:, 0], lim[:, 1], size=(5, 7))
    expect = []
    for q in qs:
        for j, v in zip(joints, q):
            d.qpos[m.joint(j).qposadr[0]] = v
        mujoco.mj_kinematics(m, d)
        b, w = m.body("robot0_base").id, m.body(wrist).id
        Rb, Rw = d.xmat[b].reshape(3, 3), d.xmat[w].reshape(3, 3)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rb.T @ Rw, Rb.T @ (d.xpos[w] - d.xpos[b])
        expect.append(T)
    state = torch.zeros(5, 9, dtype=torch.float64)
    state[:, :7] = torch.from_numpy(qs)
    _check(emb, state, "right", expect)
    assert wrist == "gripper0_" + emb.end_effector("right").root_link


def test_wrist_pose_sources_per_embodiment_and_clear_errors():
    get = embodiments.get
    assert get("human_hand").wrist_pose_source(None) == "keypoints"
    assert get("inspire").wrist_pose_source(21) == get("inspire").wrist_pose_source(42) == "state"
    assert get("gr1_fourier").wrist_pose_source(44) == "arm"
    assert get("panda_gripper").wrist_pose_source(9) == "arm"
    xhand = get("xhand")
    assert xhand.wrist_pose_source(21) == "state"
    assert xhand.wrist_pose_source(12) is None and xhand.wrist_pose_source(18) is None  # no xArm model offline
    with pytest.raises(ValueError, match="arm"):
        get("inspire").arm_wrist_pose(torch.zeros(1, 21))
    from gala_exp.embodiments.arms import WristChain, panda_arm_xml

    xml, wrist = panda_arm_xml("panda")
    with pytest.raises(ValueError, match="robot0_joint7"):
        WristChain(xml, "robot0_base", wrist, [f"robot0_joint{i}" for i in range(1, 7)])
    with pytest.raises(ValueError, match="not on the path"):
        WristChain(xml, "robot0_base", wrist, [f"robot0_joint{i}" for i in range(1, 8)] + ["gripper0_finger_joint1"])
    with pytest.raises(KeyError, match="no body"):
        WristChain(xml, "robot0_base", "nope", [])
