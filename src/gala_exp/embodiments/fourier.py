"""Fourier GR-1 hands (RoboCasa-GR1 / GR00T): ``gr1_fourier``.

State (GR00T's 44-d ``observation.state``, sliced by ``meta/modality.json``)::

    [0:7]   left_arm      [7:13]  left_hand (6)     [13:19] left_leg    [19:22] neck
    [22:29] right_arm     [29:35] right_hand (6)    [35:41] right_leg   [41:44] waist

Each hand is six actuated values in robosuite's actuator grouping: ``[pinky, ring, middle, index, thumb bend,
thumb rotation]`` (the order the Fourier/Inspire 6-DoF hand controllers use). robosuite's ``FourierLeftHand`` /
``FourierRightHand`` (``fourier_{left,right}_hand.xml``) have 11 joints per hand; ``format_action`` copies the six
values onto the 11 actuators with indices ``[0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5]`` (actuators listed pinky
intermediate/proximal, ring, middle, index, thumb distal, thumb pitch, thumb yaw). Re-indexed into the MJCF's joint
order::

    thumb_proximal_yaw  <- 5    thumb_proximal_pitch <- 4    thumb_distal <- 4
    index_proximal      <- 3    index_intermediate   <- 3
    middle_proximal     <- 2    middle_intermediate  <- 2
    ring_proximal       <- 1    ring_intermediate    <- 1
    pinky_proximal      <- 0    pinky_intermediate   <- 0

*Reading*: the six state values are joint angles (rad) of the driving joints, copied onto their coupled joints as
robosuite copies the commands; no rescaling. ``tests/embodiments/test_registry.py`` re-derives the index table from
robosuite's own ``format_action`` and the MJCF actuator list. ``native`` is the six actuated values per hand
(rad: each drives hinge joints).

Keypoint slots (``L``/``R`` are the model's side prefixes): root | ``L_thumb_proximal_base_link`` (origin) |
``L_{index,middle,ring,pinky}_proximal_link`` (origin) | ``L_thumb_distal_link`` (tip) |
``L_{finger}_intermediate_link`` (tip, its last finger links).

Wrist pose (hand-motion variant): FK of robosuite's ``GR1ArmsOnly`` with both hands attached (the mini corpus's
arm model, :mod:`gala_exp.embodiments.arms`) on ``left_arm`` = [0:7] and ``right_arm`` = [22:29]; the waist, legs
and neck are not on the model's path to a hand and are not used.
"""

from __future__ import annotations

import torch

from gala_exp.batch import SIDES
from gala_exp.contracts.gr1 import ARM_JOINTS, STATE_44_GROUPS  # the GR-1 layout's one home
from gala_exp.embodiments.keypoints import Slot, dexterous_slots
from gala_exp.embodiments.registry import Embodiment, hand_rotation, robosuite_gripper_text
from gala_exp.geometry.end_effector import EndEffector

__all__ = ["ACTUATED_TO_JOINT", "FACTORIES", "HAND_SLICES", "MODEL_FILES", "STATE_44_GROUPS", "make"]

MODEL_FILES = {"left": "fourier_left_hand.xml", "right": "fourier_right_hand.xml"}
#: GR00T modality.json slices of the 44-d state.
HAND_SLICES = {side: slice(*STATE_44_GROUPS[f"{side}_hand"]) for side in ("left", "right")}
#: For each of the 11 MJCF joints (in joint_names order), which of the 6 actuated values drives it.
ACTUATED_TO_JOINT = (5, 4, 4, 3, 3, 2, 2, 1, 1, 0, 0)
_PREFIX = {"left": "L", "right": "R"}
STATE_LAYOUT = ("44-d GR00T GR-1 state: left_hand = [7:13], right_hand = [29:35], 6 actuated values each "
                "[pinky, ring, middle, index, thumb bend, thumb rotation] (rad); the rest (arms, legs, neck, waist) "
                "unused")


def mcp_links(side: str) -> tuple[str, ...]:
    p = _PREFIX[side]
    return tuple(f"{p}_{f}_proximal_link" for f in ("index", "middle", "ring", "pinky"))


def keypoint_slots(side: str, link_names=None) -> list[Slot]:
    """The 11 keypoint slots of the ``side`` hand (module docstring)."""
    p = _PREFIX[side]
    return dexterous_slots(f"{p}_thumb_proximal_base_link", mcp_links(side), f"{p}_thumb_distal_link",
                           [f"{p}_{f}_intermediate_link" for f in ("index", "middle", "ring", "pinky")])


def _end_effector(side: str) -> EndEffector:
    text, base = robosuite_gripper_text(MODEL_FILES[side])
    return EndEffector.from_mjcf(text, base_dir=base)


#: GR00T modality.json slices of the arms: [shoulder pitch, roll, yaw, elbow pitch, wrist yaw, roll, pitch] (rad).
ARM_SLICES = {side: slice(*STATE_44_GROUPS[f"{side}_arm"]) for side in ("left", "right")}


def _arm(side: str):
    from gala_exp.embodiments.arms import WristChain, gr1_arm_xml

    xml, wrists = gr1_arm_xml()
    s = side[0]
    return WristChain(xml, "robot0_base", wrists[side], [f"robot0_{s}_{j}" for j in ARM_JOINTS])


def _arm_joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {side: state[:, sl] for side, sl in ARM_SLICES.items()}


def _native(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {side: state[:, sl] for side, sl in HAND_SLICES.items()}


def _joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
    return {side: hand[:, list(ACTUATED_TO_JOINT)] for side, hand in _native(state).items()}


def make() -> Embodiment:
    return Embodiment(
        name="gr1_fourier", kind="dexterous", sides=SIDES, state_dims=(44,), native_dim=6,
        state_layout=STATE_LAYOUT,
        models={s: f"robosuite Fourier{s.capitalize()}Hand ({f})" for s, f in MODEL_FILES.items()},
        joints_fn=_joints, native_fn=_native, end_effector_fn=_end_effector,
        rotation_fn=lambda side, ee: hand_rotation(ee, mcp_links(side)),
        native_units=("rad",) * 6, keypoints_fn=keypoint_slots,
        arm_fn=_arm, arm_joints_fn=_arm_joints, arm_dims=(44,),
    )


FACTORIES = (make,)
