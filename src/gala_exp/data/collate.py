"""Collate worker samples into a CPU batch, before the on-device geometry (`clouds.CloudBuilder`).

Every worker sample carries exactly `gala_exp.batch.SAMPLE_KEYS`; the result is a `gala_exp.batch.SampleBatch`
(its docstring lists every key, shape and dtype: B stacked in front). Joint vectors and meshes, never clouds: workers
stay free of FK and mesh sampling, which the device does for the whole batch at once (docs/design.md §4). A batch of 16
at 96x96 with two views and MANO meshes is ~2.4 MB.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from gala_exp.batch import ID_KEYS, SAMPLE_KEYS, SampleBatch

__all__ = ["collate"]


def collate(samples: Sequence[dict[str, Any]]) -> SampleBatch:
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
    batch: dict[str, Any] = {}  # filled key by key: a SampleBatch once complete
    for key in SAMPLE_KEYS:
        values = [s[key] for s in samples]
        if key == "language":
            batch[key] = [str(v) for v in values]
        elif key in ID_KEYS:
            batch[key] = torch.tensor(values, dtype=torch.int64)
        else:
            batch[key] = torch.from_numpy(np.stack(values))
    return batch
