"""Robotera XHand (V2R-Robot, the paper's real-world hand): ``xhand``.

No XHand model ships offline (its URDFs are published online only), so the user supplies one: set the environment
variable ``GALA_XHAND_URDF=/path/to/xhand_right.urdf`` (meshes where the URDF's paths point, e.g. a ``meshes/``
folder beside it; ``package://`` paths are looked up in the URDF's folder and its parents), or call
:func:`register_xhand`. Until then the embodiment is registered but building its end effector raises a
``FileNotFoundError`` that says so.

State: the 12 hand joints are the **last 12 entries** of any of these layouts::

    12-d  hand joints only
    18-d  [0:6] xArm joints (rad) | [6:18] hand joints        (the paper's 18-DoF platform, App. D)
    21-d  [0:3] wrist position | [3:9] wrist rotation 6-d | [9:21] hand joints   (the full-pose probe layout)

in the URDF's joint order (its movable ``<joint>`` elements in file order; there must be exactly 12). ``native`` is
the same 12 values, in rad (the XHand's joints are revolute). The 21-d layout records the wrist pose
(``wrist_pose``: the 6-d rotation's two columns, then Gram-Schmidt).

Keypoint slots: root | the first/last link whose name contains the finger's keyword (thumb, index, middle|mid,
ring, pinky|little|small): first -> origin (MCP level), last -> tip (the URDF is the user's, so links are matched by
name).

Canonical rotation: eq. 16 on the open hand (q = 0 clamped into the limits) with the MCPs taken at the origins of the
most proximal link whose name contains ``index``, ``middle``/``mid``, ``ring`` and ``pinky``/``little``; pass
``mcp_links`` (or ``canonical_rotation``) to :func:`register_xhand` when the URDF names its links otherwise.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import torch

from gala_exp.embodiments.keypoints import Slot, dexterous_slots
from gala_exp.embodiments.registry import Embodiment, hand_rotation, register
from gala_exp.geometry.end_effector import EndEffector
from gala_exp.geometry.rotations import rot6d_to_matrix

__all__ = ["ENV_VAR", "FACTORIES", "NUM_JOINTS", "find_mcp_links", "keypoint_slots", "make", "register_xhand"]

ENV_VAR = "GALA_XHAND_URDF"
NUM_JOINTS = 12
SUGGESTED_PATH = "~/.cache/gala_exp/xhand/xhand_right.urdf"
_FINGER_KEYWORDS = {"index": ("index",), "middle": ("middle", "mid"), "ring": ("ring",),
                    "pinky": ("pinky", "little", "small")}
_KEYPOINT_KEYWORDS = {"thumb": ("thumb",), **_FINGER_KEYWORDS}
#: The full-pose probe layout: [0:3] wrist position | [3:9] 6-d wrist rotation | [9:21] hand joints.
FULL_POSE_DIM = 21
STATE_LAYOUT = ("12-d hand joints, 18-d [6 xArm joints | 12 hand joints], or 21-d [wrist position 3 | wrist "
                "rotation 6 | 12 hand joints]; the hand joints are the last 12 entries, in the URDF's joint order")


def _missing_message(detail: str) -> str:
    return (f"xhand: {detail}. No XHand model ships offline: download the XHand URDF (with its meshes), put it "
            f"somewhere such as {SUGGESTED_PATH} with its meshes beside it, and set the environment variable "
            f"{ENV_VAR}=/path/to/xhand_right.urdf, or call gala_exp.embodiments.xhand.register_xhand(path)")


def _resolve(path) -> Path:
    if path is None:
        env = os.environ.get(ENV_VAR)
        if not env:
            raise FileNotFoundError(_missing_message(f"{ENV_VAR} is not set"))
        path = env
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(_missing_message(f"the XHand URDF {p} does not exist"))
    return p


def find_mcp_links(link_names: Sequence[str]) -> tuple[str, ...]:
    """The most proximal link of index, middle, ring and pinky, matched by name (see the module docstring)."""
    found = []
    for finger, keys in _FINGER_KEYWORDS.items():
        hits = [n for n in link_names if any(k in n.lower() for k in keys)]
        if not hits:
            raise ValueError(f"xhand: no link name contains any of {keys} ({finger} finger); links: "
                             f"{list(link_names)}. Pass mcp_links= or canonical_rotation= to register_xhand")
        found.append(hits[0])  # links are in depth-first order, so the first hit is the finger's base
    return tuple(found)


def keypoint_slots(side: str, link_names: Sequence[str]) -> list[Slot]:
    """The 11 keypoint slots, matched in ``link_names`` by keyword (module docstring)."""
    first, last = {}, {}
    for finger, keys in _KEYPOINT_KEYWORDS.items():
        hits = [n for n in link_names if any(k in n.lower() for k in keys)]
        if not hits:
            raise KeyError(f"xhand keypoints: no link name contains any of {keys} ({finger}); links: "
                           f"{list(link_names)}")
        first[finger], last[finger] = hits[0], hits[-1]  # links are in depth-first order: base first
    fingers = tuple(_FINGER_KEYWORDS)
    return dexterous_slots(first["thumb"], [first[f] for f in fingers], last["thumb"], [last[f] for f in fingers])


def make(path=None, *, mcp_links: Sequence[str] | None = None, canonical_rotation=None,
         side: str = "right") -> Embodiment:
    """The XHand embodiment for the URDF at ``path`` (default: ``$GALA_XHAND_URDF``, read when first built)."""

    def end_effector(s: str) -> EndEffector:
        ee = EndEffector.from_urdf(_resolve(path))
        if ee.num_joints != NUM_JOINTS:
            raise ValueError(f"xhand: the URDF has {ee.num_joints} movable joints {ee.joint_names}, expected "
                             f"{NUM_JOINTS}")
        return ee

    def rotation(s: str, ee: EndEffector) -> torch.Tensor:
        if canonical_rotation is not None:
            return torch.as_tensor(canonical_rotation, dtype=torch.float64).reshape(3, 3)
        return hand_rotation(ee, mcp_links if mcp_links is not None else find_mcp_links(ee.link_names))

    def joints(state: torch.Tensor) -> dict[str, torch.Tensor]:
        return {side: state[:, -NUM_JOINTS:]}

    def wrist_pose(state: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        return {side: (rot6d_to_matrix(state[:, 3:9]), state[:, 0:3])}

    return Embodiment(
        name="xhand", kind="dexterous", sides=(side,), state_dims=(12, 18, 21), native_dim=NUM_JOINTS,
        state_layout=STATE_LAYOUT, models={side: str(path) if path else f"${ENV_VAR}"},
        joints_fn=joints, native_fn=joints, end_effector_fn=end_effector, rotation_fn=rotation,
        native_units=("rad",) * NUM_JOINTS, keypoints_fn=keypoint_slots,
        wrist_pose_fn=wrist_pose, wrist_pose_dims=(FULL_POSE_DIM,),
    )


def register_xhand(path, *, mcp_links: Sequence[str] | None = None, canonical_rotation=None,
                   side: str = "right") -> Embodiment:
    """Register ``xhand`` backed by the URDF at ``path`` (replacing the default entry). Returns the embodiment."""
    _resolve(path)  # fail now, with the clear message, rather than on first use
    return register(make(path, mcp_links=mcp_links, canonical_rotation=canonical_rotation, side=side),
                    overwrite=True)


FACTORIES = (make,)
