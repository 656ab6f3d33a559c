"""Collate worker samples into a CPU batch, before the on-device geometry (`clouds.CloudBuilder`).

What a worker ships per sample (B stacked in front by `collate`; ``layout`` = `sources.BatchLayout`)::

    image            (2, V, 3, H, W) uint8    start|goal, view slot         image_mask       (V,) bool
    joints           (2, 2, J) float32        start|goal, left|right         joints_mask      (2, 2) bool   robots
    hand_vertices    (2, 2, Vmax, 3) float32  mesh vertices, metres          hand_valid       (2, 2) bool   humans
    hand_keypoints   (2, 2, 21, 3) float32    OpenPose order, metres
    wrist_pose       (2, 2, 4, 4) float32     wrist in the recording frame   wrist_pose_mask  (2, 2) bool   full-pose
    state            (S,) float32             at t                           state_mask       (S,) bool
    native           (2, 2, Jn) float32                                      native_mask      (2, 2) bool
    action           (16, A) float32          absolute, t .. t+15            action_mask      (16, A) bool
    motion_target    (18,) float32            motion_mask (3,) bool, motion_dim_mask (18,) bool
    embodiment, dataset, episode, frame, task ()  int64
    language         str

Joint vectors and meshes, never clouds: workers stay free of FK and mesh sampling, which the device does for the
whole batch at once (DESIGN §2). A batch of 16 at 96x96 with two views and MANO meshes is ~2.4 MB.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

__all__ = ["ID_KEYS", "SAMPLE_KEYS", "collate"]

ID_KEYS = ("embodiment", "dataset", "episode", "frame", "task")
SAMPLE_KEYS = (
    "image", "image_mask", "joints", "joints_mask", "hand_vertices", "hand_keypoints", "hand_valid", "wrist_pose",
    "wrist_pose_mask", "state", "state_mask", "native", "native_mask", "action", "action_mask", "motion_target",
    "motion_mask", "motion_dim_mask", *ID_KEYS, "language",
)


def collate(samples: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """List of sample dicts -> batch dict of tensors (B leading), ids int64, `language` a list of str.

    Every sample must carry exactly `SAMPLE_KEYS` (KeyError naming the difference otherwise); arrays keep their
    dtype (uint8 images, float32 values, bool masks).
    """
    if not samples:
        raise ValueError("collate: empty batch")
    keys = set(samples[0])
    if keys != set(SAMPLE_KEYS):
        raise KeyError(f"collate: sample keys differ from SAMPLE_KEYS: missing {sorted(set(SAMPLE_KEYS) - keys)}, "
                       f"unexpected {sorted(keys - set(SAMPLE_KEYS))}")
    batch: dict[str, Any] = {}
    for key in SAMPLE_KEYS:
        values = [s[key] for s in samples]
        if key == "language":
            batch[key] = [str(v) for v in values]
        elif key in ID_KEYS:
            batch[key] = torch.tensor(values, dtype=torch.int64)
        else:
            batch[key] = torch.from_numpy(np.stack(values))
    return batch
