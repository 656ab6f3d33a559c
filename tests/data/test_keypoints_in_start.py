"""`keypoints_in_start` (the hand-motion variant's input) against closed forms on synthetic pairs.

A hand that translates rigidly by ``d`` between start and goal (same joints / same hand shape): in the start's
wrist frame the goal's wrist slot is ``C R_can R_start^T d`` (x point_scale) and every other slot moves by the same
vector, while each frame's own-frame ``keypoints`` keep the wrist at zero (the motion METIS could not see).
"""

from __future__ import annotations

import pytest
import torch

from gala_exp import embodiments
from gala_exp.data.clouds import CONTRACT_KEYS, CloudBuilder
from gala_exp.embodiments.keypoints import HUMAN_KEYPOINT_INDICES
from gala_exp.geometry.hand import AXIS_CONVENTION, palm_frame
from gala_exp.geometry.rotations import rot6d_to_matrix

SCALE = 10.0


def _rotation(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return rot6d_to_matrix(torch.randn(1, 6, generator=g, dtype=torch.float64))[0]


def _batch(vocab, name: str, **over) -> dict:
    batch = {k: torch.zeros(1) for k in CONTRACT_KEYS}
    batch.update(joints=torch.zeros(1, 2, 2, 12), joints_mask=torch.zeros(1, 2, 2, dtype=torch.bool),
                 hand_vertices=torch.zeros(1, 2, 2, 21, 3), hand_keypoints=torch.zeros(1, 2, 2, 21, 3),
                 hand_valid=torch.zeros(1, 2, 2, dtype=torch.bool),
                 wrist_pose=torch.eye(4).expand(1, 2, 2, 4, 4).clone(),
                 wrist_pose_mask=torch.zeros(1, 2, 2, dtype=torch.bool),
                 embodiment=torch.tensor([vocab.index(name)]), dataset=torch.tensor([0]), episode=torch.tensor([0]),
                 frame=torch.tensor([0]), language=["x"])
    batch.update(over)
    return batch


def _robot_pair(d: torch.Tensor, R_s: torch.Tensor, p_s: torch.Tensor, goal_known: bool = True):
    vocab = list(embodiments.vocabulary())
    emb = embodiments.get("robotiq_2f85")
    q = emb.state_to_joints(torch.tensor([[0.0] * 7 + [0.3]]))["right"]  # (1, 6), the same in both frames
    joints = torch.zeros(1, 2, 2, 12)
    joints[0, :, 1, :6] = q
    jm = torch.zeros(1, 2, 2, dtype=torch.bool)
    jm[0, :, 1] = True
    pose = torch.eye(4).expand(1, 2, 2, 4, 4).clone()
    pose[0, :, 1, :3, :3] = R_s.float()
    pose[0, 0, 1, :3, 3] = p_s.float()
    pose[0, 1, 1, :3, 3] = (p_s + d).float()
    pm = torch.zeros(1, 2, 2, dtype=torch.bool)
    pm[0, 0, 1] = True
    pm[0, 1, 1] = goal_known
    builder = CloudBuilder([embodiments.get(n) for n in vocab], {}, num_points=32, point_scale=SCALE)
    out = builder(_batch(vocab, "robotiq_2f85", joints=joints, joints_mask=jm, wrist_pose=pose, wrist_pose_mask=pm),
                  train=False)
    R_can = (AXIS_CONVENTION.double() @ emb.canonical_rotation["right"].double())
    return out, R_can


def test_rigid_wrist_translation_of_a_robot_hand_is_the_goal_wrist_slot_in_the_start_frame():
    d = torch.tensor([0.03, -0.02, 0.05], dtype=torch.float64)
    R_s, p_s = _rotation(0), torch.tensor([0.4, 0.1, 0.9], dtype=torch.float64)
    out, R_can = _robot_pair(d, R_s, p_s)
    expect = SCALE * (R_can @ (R_s.T @ d))  # closed form: the displacement in the start's (canonical) wrist frame
    kin, m = out["keypoints_in_start"][0, :, 1].double(), out["keypoints_in_start_slot_mask"][0, :, 1]
    torch.testing.assert_close(kin[1, 0], expect, rtol=0, atol=1e-5)
    assert m.tolist() == out["keypoints_slot_mask"][0, :, 1].tolist()  # nothing masked: both poses known
    slots = m[1]
    torch.testing.assert_close(kin[1, slots] - kin[0, slots], expect.expand(int(slots.sum()), 3), rtol=0, atol=1e-5)
    torch.testing.assert_close(kin[0], out["keypoints"][0, 0, 1].double(), rtol=0, atol=0)  # the start: own frame
    # each frame's own-frame keypoints (METIS' earlier input, keypoint_frame=own) keep the goal's wrist at zero
    assert torch.equal(out["keypoints"][0, 1, 1, 0], torch.zeros(3))


def test_rotation_of_the_wrist_moves_the_goal_fingertips_in_the_start_frame():
    """Pure wrist rotation about the wrist (no translation): the wrist slot stays at zero, the fingertips rotate."""
    vocab = list(embodiments.vocabulary())
    R_s, R_rel = _rotation(1), _rotation(2)
    out, R_can = _robot_pair(torch.zeros(3, dtype=torch.float64), R_s, torch.zeros(3, dtype=torch.float64))
    own = out["keypoints"][0, 0, 1].double() / SCALE  # canonical, start frame = goal's own frame
    pose = torch.eye(4).expand(1, 2, 2, 4, 4).clone()
    pose[0, 0, 1, :3, :3], pose[0, 1, 1, :3, :3] = R_s.float(), (R_s @ R_rel).float()
    pm = torch.zeros(1, 2, 2, dtype=torch.bool)
    pm[0, :, 1] = True
    emb = embodiments.get("robotiq_2f85")
    joints = torch.zeros(1, 2, 2, 12)
    joints[0, :, 1, :6] = emb.state_to_joints(torch.tensor([[0.0] * 7 + [0.3]]))["right"]
    jm = torch.zeros(1, 2, 2, dtype=torch.bool)
    jm[0, :, 1] = True
    builder = CloudBuilder([embodiments.get(n) for n in vocab], {}, num_points=32, point_scale=SCALE)
    out = builder(_batch(vocab, "robotiq_2f85", joints=joints, joints_mask=jm, wrist_pose=pose, wrist_pose_mask=pm),
                  train=False)
    kin = out["keypoints_in_start"][0, 1, 1].double() / SCALE
    slots = out["keypoints_in_start_slot_mask"][0, 1, 1]
    expect = own @ (R_can @ R_rel @ R_can.T).T  # x_s = R_rel x_g in root axes, seen through R_can
    torch.testing.assert_close(kin[slots], expect[slots], rtol=0, atol=1e-5)


def test_unknown_wrist_pose_masks_the_goal_wrist_slot_and_keeps_the_own_frame_goal():
    out, _ = _robot_pair(torch.tensor([0.03, 0.0, 0.0], dtype=torch.float64), _rotation(3),
                         torch.zeros(3, dtype=torch.float64), goal_known=False)
    m, own_m = out["keypoints_in_start_slot_mask"][0, :, 1], out["keypoints_slot_mask"][0, :, 1]
    assert not m[1, 0] and m[1, 1:].tolist() == own_m[1, 1:].tolist() and m[0].tolist() == own_m[0].tolist()
    torch.testing.assert_close(out["keypoints_in_start"][0, 1, 1], out["keypoints"][0, 1, 1], rtol=0, atol=0)


def test_rigid_translation_of_a_human_hand_is_the_goal_wrist_slot_in_the_start_palm_frame():
    vocab = list(embodiments.vocabulary())
    g = torch.Generator().manual_seed(0)
    kp = torch.randn(21, 3, generator=g, dtype=torch.float64) * 0.04 + torch.tensor([0.0, 0.0, 0.5],
                                                                                    dtype=torch.float64)
    d = torch.tensor([-0.02, 0.04, 0.01], dtype=torch.float64)
    hk = torch.zeros(1, 2, 2, 21, 3)
    hk[0, 0, 0], hk[0, 1, 0] = kp.float(), (kp + d).float()
    valid = torch.zeros(1, 2, 2, dtype=torch.bool)
    valid[0, :, 0] = True
    faces = torch.tensor([[0, 5, 17], [5, 9, 13], [5, 13, 17], [0, 1, 5]])
    builder = CloudBuilder([embodiments.get(n) for n in vocab], {0: faces}, num_points=32, point_scale=SCALE)
    out = builder(_batch(vocab, "human_hand", hand_keypoints=hk, hand_vertices=hk.clone(), hand_valid=valid),
                  train=False)
    R, _, ok = palm_frame(kp)
    assert bool(ok)
    expect = SCALE * (AXIS_CONVENTION.double() @ (R.T @ d))
    kin = out["keypoints_in_start"][0, :, 0].double()
    torch.testing.assert_close(kin[1, 0], expect, rtol=0, atol=1e-4)
    torch.testing.assert_close(kin[1] - kin[0], expect.expand(11, 3), rtol=0, atol=1e-4)
    assert out["keypoints_in_start_slot_mask"][0, :, 0].all()
    assert torch.equal(out["keypoints"][0, 1, 0, 0], torch.zeros(3))  # own frame: the wrist never moves
    assert len(HUMAN_KEYPOINT_INDICES) == kin.shape[1]


@pytest.mark.parametrize("train", [False, True])
def test_keypoints_in_start_are_augmented_with_the_clouds_transform(train):
    """The same (sample, hand) transform as the clouds and keypoints: the start frames of both keys agree."""
    from gala_exp.geometry.augment import PairAugment

    vocab = list(embodiments.vocabulary())
    emb = embodiments.get("robotiq_2f85")
    joints = torch.zeros(1, 2, 2, 12)
    joints[0, :, 1, :6] = emb.state_to_joints(torch.tensor([[0.0] * 7 + [0.3]]))["right"]
    jm = torch.zeros(1, 2, 2, dtype=torch.bool)
    jm[0, :, 1] = True
    builder = CloudBuilder([embodiments.get(n) for n in vocab], {}, num_points=32, point_scale=SCALE,
                           augment=PairAugment(rot_deg=20.0, scale=(0.9, 1.1), trans=0.1))
    out = builder(_batch(vocab, "robotiq_2f85", joints=joints, joints_mask=jm), train=train)
    m = out["keypoints_slot_mask"][0, 0, 1]
    torch.testing.assert_close(out["keypoints_in_start"][0, 0, 1][m], out["keypoints"][0, 0, 1][m], rtol=0, atol=1e-6)
