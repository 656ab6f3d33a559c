"""The K = 11 hand keypoints of the batch contract (DESIGN §3, the hand-motion variant) for humans and robots.

One slot layout for every embodiment, so METIS-style models see the same interface everywhere::

    slot  0 wrist | 1 thumb_cmc  2 index_mcp  3 middle_mcp  4 ring_mcp  5 pinky_mcp
                  | 6 thumb_tip  7 index_tip  8 middle_tip  9 ring_tip  10 pinky_tip

Humans: OpenPose indices ``HUMAN_KEYPOINT_INDICES = (0, 1, 5, 9, 13, 17, 4, 8, 12, 16, 20)`` of the sidecar's 21
keypoints (the thumb's MCP-level slot is its CMC joint, the base of the thumb as the other four slots are the bases
of their fingers).

Robots (*reading*: App. A has no robot keypoints; this is our documented choice). Each slot is one of

- ``("root",)``        the end effector's root origin (the robot's "wrist"),
- ``("origin", link)`` the origin of a link frame: for robosuite's hands a finger's joint sits at its link origin,
  so the proximal link's origin is its MCP joint (the same points ``registry.hand_rotation`` builds eq. 16 from),
- ``("tip", link)``    the vertex of the link's mesh farthest from the link origin — on a distal phalanx, the
  fingertip; on a gripper jaw, the jaw tip (a fixed point of the link, found once from the model's mesh),
- ``None``             no such point: the slot is masked (``keypoints_slot_mask``) and zero.

Per embodiment (``L``/``R``, ``l``/``r`` are the models' own side prefixes)::

    inspire       root | l_thumb_proximal_1 (origin) | l_{index,middle,ring,pinky}_proximal (origin)
                       | l_thumb_distal (tip) | l_{index,middle,ring,pinky}_distal (tip)
    gr1_fourier   root | L_thumb_proximal_base_link (origin) | L_{finger}_proximal_link (origin)
                       | L_thumb_distal_link (tip) | L_{finger}_intermediate_link (tip)   (its last finger links)
    robotiq_2f85  root | - | - - - - | left_inner_finger (tip) -> thumb_tip | right_inner_finger (tip) -> index_tip
    panda_gripper root | - | - - - - | finger_joint1_tip (tip) -> thumb_tip | finger_joint2_tip (tip) -> index_tip
    xhand         root | the first/last link whose name contains the finger's keyword (thumb, index, middle|mid,
                       ring, pinky|little|small): first -> origin (MCP level), last -> tip   (the URDF is the user's)

Grippers fill the two fingertip slots their jaws stand for: robosuite's "left" jaw is canonical +x, the thumb side
(``embodiments.registry``), so it takes ``thumb_tip`` and the other jaw ``index_tip``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from gala_exp.geometry.end_effector import EndEffector

__all__ = [
    "HUMAN_KEYPOINT_INDICES",
    "KEYPOINT_SLOTS",
    "NUM_KEYPOINTS",
    "RobotKeypoints",
    "robot_keypoint_spec",
]

KEYPOINT_SLOTS: tuple[str, ...] = (
    "wrist", "thumb_cmc", "index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp",
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip",
)
NUM_KEYPOINTS = len(KEYPOINT_SLOTS)
#: OpenPose hand indices of the slots (wrist, thumb CMC + 4 MCPs, 5 fingertips).
HUMAN_KEYPOINT_INDICES: tuple[int, ...] = (0, 1, 5, 9, 13, 17, 4, 8, 12, 16, 20)

_FINGERS = ("index", "middle", "ring", "pinky")
_XHAND_KEYWORDS = {"thumb": ("thumb",), "index": ("index",), "middle": ("middle", "mid"), "ring": ("ring",),
                   "pinky": ("pinky", "little", "small")}

Slot = tuple | None


def _dexterous(thumb_base: str, mcps: Sequence[str], thumb_tip: str, tips: Sequence[str]) -> list[Slot]:
    return ([("root",), ("origin", thumb_base)] + [("origin", m) for m in mcps]
            + [("tip", thumb_tip)] + [("tip", t) for t in tips])


def _gripper(left_tip: str, right_tip: str) -> list[Slot]:
    return [("root",), None, None, None, None, None, ("tip", left_tip), ("tip", right_tip), None, None, None]


def robot_keypoint_spec(embodiment: str, side: str, link_names: Sequence[str]) -> list[Slot]:
    """The 11 slot definitions of one robot hand (see the module docstring).

    Args:
        embodiment: registry name.
        side: "left" | "right".
        link_names: the end effector's ``link_names`` (checked; used to match xhand's links by name).

    Raises:
        KeyError: an embodiment without a keypoint table, or a table naming a link the model lacks.
    """
    if embodiment == "inspire":
        p = {"left": "l", "right": "r"}[side]
        spec = _dexterous(f"{p}_thumb_proximal_1", [f"{p}_{f}_proximal" for f in _FINGERS], f"{p}_thumb_distal",
                          [f"{p}_{f}_distal" for f in _FINGERS])
    elif embodiment == "gr1_fourier":
        p = {"left": "L", "right": "R"}[side]
        spec = _dexterous(f"{p}_thumb_proximal_base_link", [f"{p}_{f}_proximal_link" for f in _FINGERS],
                          f"{p}_thumb_distal_link", [f"{p}_{f}_intermediate_link" for f in _FINGERS])
    elif embodiment == "robotiq_2f85":
        spec = _gripper("left_inner_finger", "right_inner_finger")
    elif embodiment == "panda_gripper":
        spec = _gripper("finger_joint1_tip", "finger_joint2_tip")
    elif embodiment == "xhand":
        first, last = {}, {}
        for finger, keys in _XHAND_KEYWORDS.items():
            hits = [n for n in link_names if any(k in n.lower() for k in keys)]
            if not hits:
                raise KeyError(f"xhand keypoints: no link name contains any of {keys} ({finger}); links: "
                               f"{list(link_names)}")
            first[finger], last[finger] = hits[0], hits[-1]  # links are in depth-first order: base first
        spec = _dexterous(first["thumb"], [first[f] for f in _FINGERS], last["thumb"], [last[f] for f in _FINGERS])
    else:
        raise KeyError(f"no robot keypoint table for embodiment {embodiment!r}; add one to "
                       f"gala_exp.data.keypoints.robot_keypoint_spec (tables exist for inspire, gr1_fourier, "
                       f"robotiq_2f85, panda_gripper, xhand)")
    missing = [s[1] for s in spec if s is not None and s[0] != "root" and s[1] not in link_names]
    if missing:
        raise KeyError(f"{embodiment} ({side}) keypoints name links {missing} the model lacks; links: "
                       f"{list(link_names)}")
    return spec


class RobotKeypoints:
    """Batched keypoints of one robot hand in its root frame, by forward kinematics.

    Args:
        ee: the end effector (any device; the constants follow ``ee.device``).
        spec: 11 slots from :func:`robot_keypoint_spec`.

    Attributes:
        slot_mask: (K,) bool, which slots exist for this hand.
    """

    def __init__(self, ee: EndEffector, spec: Sequence[Slot]) -> None:
        if len(spec) != NUM_KEYPOINTS:
            raise ValueError(f"keypoint spec must have {NUM_KEYPOINTS} slots, got {len(spec)}")
        link_idx, offsets, mask, is_link = [], [], [], []
        for slot in spec:
            if slot is None or slot[0] == "root":
                link_idx.append(0)
                offsets.append(np.zeros(3))
                is_link.append(False)
                mask.append(slot is not None)
                continue
            kind, link = slot
            i = ee.link_names.index(link)
            if kind == "origin":
                off = np.zeros(3)
            elif kind == "tip":
                v = np.asarray(ee.link_meshes[i].vertices, dtype=np.float64)
                off = v[np.argmax(np.linalg.norm(v, axis=1))]
            else:
                raise ValueError(f"unknown keypoint slot kind {kind!r} (expected 'root', 'origin' or 'tip')")
            link_idx.append(i)
            offsets.append(off)
            is_link.append(True)
            mask.append(True)
        self.ee = ee
        self.link_index = torch.tensor(link_idx, dtype=torch.long, device=ee.device)
        self.offsets = torch.tensor(np.stack(offsets), dtype=ee.dtype, device=ee.device)  # (K, 3) link frames
        self.from_link = torch.tensor(is_link, dtype=torch.bool, device=ee.device)
        self.slot_mask = torch.tensor(mask, dtype=torch.bool, device=ee.device)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """q: (B, J) joints in ``ee.joint_names`` order -> (B, K, 3) root-frame keypoints (masked slots zero)."""
        T = self.ee.link_transforms(q)[:, self.link_index]  # (B, K, 4, 4)
        kp = (T[..., :3, :3] @ self.offsets[:, :, None]).squeeze(-1) + T[..., :3, 3]
        # the root slot is the origin of the root frame itself; absent slots are zero
        return torch.where(self.from_link[:, None], kp, torch.zeros_like(kp))
