"""Robotiq 2F-85 on DROID's Franka: ``robotiq_2f85``.

State (DROID ``observation.state``, 8-d)::

    [0:7]  Franka arm joint positions (rad)      clouds are in the gripper's root frame; the
                                                 hand-motion variant's wrist pose is their FK
    [7]    gripper position in [0, 1]            0 = open, 1 = closed

Model: robosuite's ``Robotiq85Gripper`` (``robotiq_gripper_85.xml``), root body ``robotiq_85_adapter_link``, six
joints in MJCF order::

    finger_joint, left_inner_finger_joint, left_inner_knuckle_joint,
    right_outer_knuckle_joint, right_inner_finger_joint, right_inner_knuckle_joint

Mapping (the one embodiment-specific piece, App. A-b). The MJCF couples the joints only softly (two fixed tendons
with springs; no equality constraints), and robosuite drives the two outer knuckles (``finger_joint``,
``right_outer_knuckle_joint``) with one command rescaled to their actuators' ``ctrlrange`` [0, 0.8], i.e. the joint
ranges [0, 0.8]: robosuite's "-1 open, +1 closed" lands on 0 (open) and 0.8 (closed). So the driver angle is
``θ = 0.8 g``. The other four joints follow the 2F-85's four-bar linkage: the inner knuckle is parallel to the outer
one (``+θ``) and the inner finger counter-rotates so that the pad keeps its orientation (``-θ``)::

    q = [θ, -θ, θ, θ, -θ, θ]

(``tests/embodiments/test_registry.py`` checks that under this map the inner knuckle stays attached to the inner
finger over the whole range, as a closed linkage must.) The file declares mesh ``robotiq_arg2f_base_link`` twice, the
second pointing at a file that does not exist; MuJoCo refuses the repeated name, so the duplicate is dropped in
memory on load (robosuite does the same when it merges models). The file has no ``<compiler angle>``: alone, MuJoCo
would read its joint ranges in degrees, while robosuite's world compiles it in radians; it is loaded in radians
(``registry.robosuite_gripper_text``). Nothing in site-packages is edited.

``native`` is the recorded gripper position itself, ``state[:, 7:8]`` in [0, 1]: its unit is ``"opening"`` (a
normalised command), not an angle. Keypoint slots: root | - | - - - - | ``left_inner_finger`` (tip) -> thumb_tip |
``right_inner_finger`` (tip) -> index_tip.
"""

from __future__ import annotations

import torch

from gala_exp.embodiments.keypoints import gripper_slots
from gala_exp.embodiments.registry import Embodiment, robosuite_gripper_text
from gala_exp.geometry.end_effector import EndEffector

__all__ = ["CANONICAL_ROTATION", "CLOSED_ANGLE", "FACTORIES", "JOINT_SIGNS", "MODEL_FILE", "load_model_text", "make"]

MODEL_FILE = "robotiq_gripper_85.xml"
#: Driver (outer knuckle) angle at gripper position 1: the upper limit of ``finger_joint`` and of its actuator.
CLOSED_ANGLE = 0.8
#: Each model joint as a multiple of the driver angle θ, in the MJCF's joint order (four-bar linkage, see above).
JOINT_SIGNS = (1.0, -1.0, 1.0, 1.0, -1.0, 1.0)
LEFT_JAW = ("left_outer_knuckle", "left_inner_finger", "left_inner_knuckle")
RIGHT_JAW = ("right_outer_knuckle", "right_inner_finger", "right_inner_knuckle")
#: Root (``robotiq_85_adapter_link``) -> canonical, rows = canonical x, y, z in root coordinates. The fingers extend
#: along root +z (the approach, canonical +y); the left jaw sits at root -y (canonical +x, the thumb side); z = x × y
#: is then root -x. Checked against the model geometry by ``registry.gripper_rotation`` in the tests.
CANONICAL_ROTATION = ((0.0, -1.0, 0.0),
                      (0.0, 0.0, 1.0),
                      (-1.0, 0.0, 0.0))
STATE_LAYOUT = "8-d DROID state: [0:7] arm joint positions (rad), [7] gripper position in [0, 1] (0 open, 1 closed)"


def load_model_text() -> tuple[str, str]:
    """-> (repaired MJCF text, its directory): angles in radians as robosuite reads them, the repeated mesh dropped."""
    return robosuite_gripper_text(MODEL_FILE, drop_duplicate_meshes=True)


def _end_effector(side: str) -> EndEffector:
    text, base = load_model_text()
    return EndEffector.from_mjcf(text, base_dir=base)


def _joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    theta = CLOSED_ANGLE * state[:, 7:8]
    return {"right": theta * theta.new_tensor(JOINT_SIGNS)}


def _native(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"right": state[:, 7:8]}


def _arm(side: str):
    from gala_exp.embodiments.arms import WristChain, panda_arm_xml

    xml, wrist = panda_arm_xml("robotiq85")
    return WristChain(xml, "robot0_base", wrist, [f"robot0_joint{i}" for i in range(1, 8)])


def _arm_joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {"right": state[:, 0:7]}


def make() -> Embodiment:
    return Embodiment(
        name="robotiq_2f85", kind="gripper", sides=("right",), state_dims=(8,), native_dim=1,
        state_layout=STATE_LAYOUT, models={"right": f"robosuite Robotiq85Gripper ({MODEL_FILE}, repaired)"},
        arm_fn=_arm, arm_joints_fn=_arm_joints, arm_dims=(8,),
        joints_fn=_joints, native_fn=_native, end_effector_fn=_end_effector,
        rotation_fn=lambda side, ee: torch.tensor(CANONICAL_ROTATION),
        native_units=("opening",),
        keypoints_fn=lambda side, links: gripper_slots("left_inner_finger", "right_inner_finger"),
    )


FACTORIES = (make,)
