"""Robot hand keypoints by forward kinematics: the 11 slots of the batch contract (docs/design.md §3, the hand-motion
variant) evaluated on a batch of joint configurations.

The slot layout (wrist, thumb CMC + 4 MCPs, 5 fingertips) and the human slots' OpenPose indices live in
:mod:`gala_exp.embodiments.keypoints`; which link stands behind each slot of a robot hand is its embodiment's
``keypoint_spec(side)``, declared by the embodiment's module. This module only turns those slots into points.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from gala_exp.embodiments.keypoints import NUM_KEYPOINT_SLOTS, Slot
from gala_exp.geometry.end_effector import EndEffector

__all__ = ["RobotKeypoints"]


class RobotKeypoints:
    """Batched keypoints of one robot hand in its root frame, by forward kinematics.

    Args:
        ee: the end effector (any device; the constants follow ``ee.device``).
        spec: 11 slots from ``Embodiment.keypoint_spec(side)``.

    Attributes:
        slot_mask: (K,) bool, which slots exist for this hand.
    """

    def __init__(self, ee: EndEffector, spec: Sequence[Slot]) -> None:
        if len(spec) != NUM_KEYPOINT_SLOTS:
            raise ValueError(f"keypoint spec must have {NUM_KEYPOINT_SLOTS} slots, got {len(spec)}")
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

    def __call__(self, q: torch.Tensor, transforms: torch.Tensor | None = None) -> torch.Tensor:
        """q: (B, J) joints in ``ee.joint_names`` order -> (B, K, 3) root-frame keypoints (masked slots zero).
        ``transforms``: ``ee.link_transforms(q)`` when the caller has it already."""
        T = (self.ee.link_transforms(q) if transforms is None else transforms)[:, self.link_index]  # (B, K, 4, 4)
        kp = (T[..., :3, :3] @ self.offsets[:, :, None]).squeeze(-1) + T[..., :3, 3]
        # the root slot is the origin of the root frame itself; absent slots are zero
        return torch.where(self.from_link[:, None], kp, torch.zeros_like(kp))
