"""Fixtures of the stage-2 tests: the tiny VLA of conf/model/vla.yaml (tiny Qwen2.5-VL + tiny head + gala.mini's
bridge) and stage-2 batches of the batch contract (gala_exp.models.vla.module)."""

from __future__ import annotations

import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

INSTRUCTIONS = ["pick up the red cup", "open the drawer with the left hand and put the apple in it", "x",
                "place the bowl on the shelf"]


def make_batch(B: int = 4, *, seed: int = 0, size: int = 224, num_tokens: int = 8, has_action=None) -> dict:
    g = torch.Generator().manual_seed(seed)
    state_mask = torch.zeros(B, 128, dtype=torch.bool)
    state_mask[:, :58] = True  # GR1: 58-d state padded to 128
    action_mask = torch.zeros(B, 16, 128, dtype=torch.bool)
    action_mask[:, :, :29] = True  # GR1: 29-d actions padded to 128
    return {
        "image": torch.randint(0, 256, (B, size, size, 3), generator=g, dtype=torch.uint8),
        "language": [INSTRUCTIONS[i % len(INSTRUCTIONS)] for i in range(B)],
        "state": torch.randn(B, 128, generator=g), "state_mask": state_mask,
        "action": torch.randn(B, 16, 128, generator=g), "action_mask": action_mask,
        "embodiment_id": torch.tensor([24, 1, 24, 3][:B] + [0] * max(0, B - 4)),
        "code_targets": torch.randint(-1, 8, (B, num_tokens), generator=g),
        "has_action": torch.ones(B, dtype=torch.bool) if has_action is None else torch.tensor(has_action),
    }


@pytest.fixture(scope="module")
def tiny_cfg(tmp_path_factory):
    from gala_testing import compose_config

    return compose_config(["model=vla"], tmp_path=tmp_path_factory.mktemp("vla"))


@pytest.fixture
def tiny_vla(tiny_cfg, one_thread):
    """A fresh tiny VLAModule (seed 0), in eval mode (no dropout)."""
    import hydra

    torch.manual_seed(0)
    return hydra.utils.instantiate(tiny_cfg.model).eval()


@pytest.fixture
def batch_factory():
    """``batch_factory(B, **kw)`` -> a stage-2 batch (make_batch)."""
    return make_batch
