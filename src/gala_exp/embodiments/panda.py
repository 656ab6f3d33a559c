"""Franka Panda gripper: ``panda_gripper``.

State (robosuite's Panda proprioception: ``robot0_joint_pos`` then ``robot0_gripper_qpos``, 9-d)::

    [0:7]  arm joint positions (rad)             clouds are in the gripper's root frame; the
                                                 hand-motion variant's wrist pose is their FK
    [7]    finger_joint1 (m), in [0, 0.04]       0.04 = open
    [8]    finger_joint2 (m), in [-0.04, 0]      -0.04 = open

Model: robosuite's ``PandaGripper`` (``panda_gripper.xml``), root body ``right_gripper``; its two slide joints are
exactly the two reported finger positions, so the map is the identity on ``state[:, 7:9]`` (not clamped: the
kinematics are valid a little beyond the limits, where noisy recordings may stray). ``native`` is the same two finger
positions (m: slide joints).

Keypoint slots: root | - | - - - - | ``finger_joint1_tip`` (tip) -> thumb_tip | ``finger_joint2_tip`` (tip) ->
index_tip.
"""

from __future__ import annotations

import torch

from gala_exp.embodiments.keypoints import gripper_slots
from gala_exp.embodiments.registry import Embodiment, robosuite_gripper_text
from gala_exp.geometry.end_effector import EndEffector

__all__ = ["CANONICAL_ROTATION", "FACTORIES", "MODEL_FILE", "make"]

MODEL_FILE = "panda_gripper.xml"
LEFT_JAW = ("leftfinger", "finger_joint1_tip")
RIGHT_JAW = ("rightfinger", "finger_joint2_tip")
OPEN_Q = (0.04, -0.04)
#: Root (``right_gripper``) -> canonical, rows = canonical x, y, z in root coordinates. The fingers extend along root
#: +z (the approach, canonical +y); ``finger_joint1`` (axis root -x, open at +0.04) puts the left finger at root -x
#: (canonical +x, the thumb side); z = x × y is then root +y. Checked against the model geometry by
#: ``registry.gripper_rotation`` in the tests.
CANONICAL_ROTATION = ((-1.0, 0.0, 0.0),
                      (0.0, 0.0, 1.0),
                      (0.0, 1.0, 0.0))
STATE_LAYOUT = ("9-d robosuite Panda state: [0:7] arm joint positions (rad), [7] finger_joint1 (m, 0..0.04), "
                "[8] finger_joint2 (m, -0.04..0)")


def _end_effector(side: str) -> EndEffector:
    text, base = robosuite_gripper_text(MODEL_FILE)
    return EndEffector.from_mjcf(text, base_dir=base)


def _joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"right": state[:, 7:9]}


def _arm(side: str):
    from gala_exp.embodiments.arms import WristChain, panda_arm_xml

    xml, wrist = panda_arm_xml("panda")
    return WristChain(xml, "robot0_base", wrist, [f"robot0_joint{i}" for i in range(1, 8)])


def _arm_joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"right": state[:, 0:7]}


def make() -> Embodiment:
    return Embodiment(
        name="panda_gripper", kind="gripper", sides=("right",), state_dims=(9,), native_dim=2,
        state_layout=STATE_LAYOUT, models={"right": f"robosuite PandaGripper ({MODEL_FILE})"},
        arm_fn=_arm, arm_joints_fn=_arm_joints, arm_dims=(9,),
        joints_fn=_joints, native_fn=_joints, end_effector_fn=_end_effector,
        rotation_fn=lambda side, ee: torch.tensor(CANONICAL_ROTATION),
        native_units=("m", "m"), keypoints_fn=lambda side, links: gripper_slots(LEFT_JAW[1], RIGHT_JAW[1]),
    )


FACTORIES = (make,)
