"""Synthetic batches on the training batch contract (docs/design.md §3), for tests and benchmarks: random values of
the right shapes, with invalid hands (zeros, mask false) and a missing image, so every mask path is exercised."""

from __future__ import annotations

import torch

__all__ = ["contract_batch", "gripper_slots"]


def gripper_slots(K: int) -> torch.Tensor:
    """(K,) bool: a parallel gripper's slots (wrist and two jaw tips, as `embodiments.keypoints.gripper_slots`)."""
    m = torch.zeros(K, dtype=torch.bool)
    m[[0, 6, 7]] = True
    return m


def contract_batch(B=4, V=1, H=64, W=64, N=256, K=21, J=24, seed=0) -> dict:
    """A batch on the contract (docs/design.md §3), with some invalid hands (zeros, mask False) and one missing image."""
    g = torch.Generator().manual_seed(seed)
    invalid = torch.ones(B, 2, 2, dtype=torch.bool)
    invalid[1, 0, 1] = False  # right hand missing at the start only
    invalid[2, :, 0] = False  # left hand missing in both frames
    invalid[3, 1, 1] = False  # right hand missing at the goal
    image_mask = torch.ones(B, V, dtype=torch.bool)
    image_mask[3, 0] = False
    image = torch.randint(0, 256, (B, 2, V, 3, H, W), dtype=torch.uint8, generator=g)
    image[~image_mask[:, None].expand(B, 2, V)] = 0

    def hands(*shape):
        x = torch.randn(B, 2, 2, *shape, generator=g) * 0.5
        return torch.where(invalid.reshape(B, 2, 2, *([1] * len(shape))), x, torch.zeros(()))

    # keypoint slots: sample 0's right hand and sample 2's right hand are grippers (3 of K slots, the rest empty)
    slots = invalid[..., None].expand(B, 2, 2, K).clone()
    for b in (0, 2):
        if b < B:
            slots[b, :, 1] &= gripper_slots(K)
    keypoints = torch.where(slots[..., None], hands(K, 3), torch.zeros(()))
    # the same hands in the start frame's wrist frame: the goal moved by a wrist displacement
    shift = torch.zeros(B, 2, 2, 1, 3)
    shift[:, 1] = torch.randn(B, 2, 1, 3, generator=g) * 0.3
    in_start = torch.where(slots[..., None], keypoints + shift, torch.zeros(()))
    return {
        "image": image, "image_mask": image_mask,
        "points": hands(N, 3), "points_mask": invalid.clone(),
        "keypoints": keypoints, "keypoints_mask": invalid.clone(), "keypoints_slot_mask": slots,
        "keypoints_in_start": in_start, "keypoints_in_start_slot_mask": slots.clone(),
        "native": hands(J), "native_mask": invalid.clone(),
        "state": torch.randn(B, 21, generator=g), "state_mask": torch.ones(B, dtype=torch.bool),
        "motion_target": torch.zeros(B, 18), "motion_mask": torch.zeros(B, 3, dtype=torch.bool),
        "embodiment": torch.tensor([0, 1, 2, 0])[:B], "dataset": torch.zeros(B, dtype=torch.long),
        "episode": torch.arange(B), "frame": torch.zeros(B, dtype=torch.long), "task": torch.zeros(B, dtype=torch.long),
        "language": ["pick the cube"] * B,
    }
