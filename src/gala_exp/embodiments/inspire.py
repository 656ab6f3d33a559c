"""Inspire hands (robosuite's GR-1 alternative hands) as the mini corpus's full-pose probe embodiment: ``inspire``.

State, one hand (21-d, the right hand)::

    [0:3]   wrist position (m), in the recording's world frame
    [3:9]   wrist rotation, 6-d: the first two columns of the rotation matrix, R[:, 0] then R[:, 1]
    [9:21]  the 12 finger joints (rad), in the MJCF's joint order (see ``joint_names``)::

            thumb_proximal_1, thumb_proximal_2, thumb_middle, thumb_distal,
            index_proximal, index_distal, middle_proximal, middle_distal,
            ring_proximal, ring_distal, pinky_proximal, pinky_distal

Two hands (42-d): ``[left hand 21 | right hand 21]``, each laid out as above. ``state_to_joints`` returns the 12
finger joints of each hand present ({"right"} for 21-d, {"left", "right"} for 42-d); the wrist pose does not enter
the cloud (clouds are in the hand's root frame, docs/design.md §3) but feeds the motion probe's translation/rotation
targets: :func:`wrist_pose`. ``native`` is the same 12 joints. Model: robosuite's ``InspireLeftHand`` /
``InspireRightHand`` (``inspire_{left,right}_hand.xml``; 12 joints — robosuite drives them from 6 actuated values,
but the probe embodiment records all 12), collision meshes (the same STL files as the visual ones, ~110k faces per
hand). ``native_units``: 12 x rad (hinge joints).

Keypoint slots (``l``/``r`` are the model's side prefixes): root | ``l_thumb_proximal_1`` (origin) |
``l_{index,middle,ring,pinky}_proximal`` (origin) | ``l_thumb_distal`` (tip) | ``l_{finger}_distal`` (tip).
"""

from __future__ import annotations

import torch

from gala_exp.batch import SIDES
from gala_exp.embodiments.keypoints import Slot, dexterous_slots
from gala_exp.embodiments.registry import Embodiment, hand_rotation, robosuite_gripper_text
from gala_exp.geometry.end_effector import EndEffector
from gala_exp.geometry.rotations import rot6d_to_matrix

__all__ = ["FACTORIES", "MODEL_FILES", "keypoint_slots", "make", "wrist_pose"]

MODEL_FILES = {"left": "inspire_left_hand.xml", "right": "inspire_right_hand.xml"}
HAND_DIM = 21
NUM_FINGER_JOINTS = 12
_PREFIX = {"left": "l", "right": "r"}
STATE_LAYOUT = ("21-d (right hand) or 42-d ([left 21 | right 21]) full-pose state: per hand [0:3] wrist position "
                "(m), [3:9] wrist rotation as R[:, 0], R[:, 1], [9:21] 12 finger joints (rad) in MJCF joint order")


def mcp_links(side: str) -> tuple[str, ...]:
    p = _PREFIX[side]
    return tuple(f"{p}_{f}_proximal" for f in ("index", "middle", "ring", "pinky"))


def keypoint_slots(side: str, link_names=None) -> list[Slot]:
    """The 11 keypoint slots of the ``side`` hand (module docstring)."""
    p = _PREFIX[side]
    fingers = ("index", "middle", "ring", "pinky")
    return dexterous_slots(f"{p}_thumb_proximal_1", mcp_links(side), f"{p}_thumb_distal",
                           [f"{p}_{f}_distal" for f in fingers])


def _hands(state: torch.Tensor) -> dict[str, torch.Tensor]:
    if state.shape[1] == HAND_DIM:
        return {"right": state}
    return {"left": state[:, :HAND_DIM], "right": state[:, HAND_DIM:]}


def _joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {side: h[:, 9:21] for side, h in _hands(state).items()}


def _wrist_pose(state: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    return {side: (rot6d_to_matrix(h[:, 3:9]), h[:, 0:3]) for side, h in _hands(state).items()}


def wrist_pose(state: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """state (B, 21 | 42) -> {side: (R (B, 3, 3), p (B, 3))}, the wrist pose of each hand present (validated as
    ``state_to_joints`` validates; the same as ``get("inspire").wrist_pose``)."""
    return make().wrist_pose(state)


def _end_effector(side: str) -> EndEffector:
    text, base = robosuite_gripper_text(MODEL_FILES[side])
    return EndEffector.from_mjcf(text, base_dir=base)


def make() -> Embodiment:
    return Embodiment(
        name="inspire", kind="dexterous", sides=SIDES, state_dims=(HAND_DIM, 2 * HAND_DIM),
        native_dim=NUM_FINGER_JOINTS, state_layout=STATE_LAYOUT,
        models={s: f"robosuite Inspire{s.capitalize()}Hand ({f})" for s, f in MODEL_FILES.items()},
        joints_fn=_joints, native_fn=_joints, end_effector_fn=_end_effector,
        rotation_fn=lambda side, ee: hand_rotation(ee, mcp_links(side)),
        native_units=("rad",) * NUM_FINGER_JOINTS, keypoints_fn=keypoint_slots,
        wrist_pose_fn=_wrist_pose, wrist_pose_dims=(HAND_DIM, 2 * HAND_DIM),
    )


FACTORIES = (make,)
