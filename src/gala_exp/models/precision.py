"""Mixed precision keeps fp32 master weights (docs/design.md §10).

Lightning's ``*-mixed`` precisions (and FSDP's mixed precision under them) autocast the compute but update each
parameter in the dtype it is stored in. A parameter stored in bf16 loses AdamW's small updates: with 8 significant
bits, 0.02 + 5e-5 rounds back to 0.02. :func:`check_fp32_masters` refuses that combination before the first step.
"""

from __future__ import annotations

from torch import nn

__all__ = ["check_fp32_masters"]


def check_fp32_masters(module: nn.Module, precision: str | int | None) -> None:
    """Raise ValueError when ``precision`` is a mixed one (``16-mixed``, ``bf16-mixed``) and a trainable parameter
    of ``module`` is not stored in fp32 (``*-true`` precisions ask for low-precision storage on purpose)."""
    if precision is None or "mixed" not in str(precision):
        return
    low = sorted({(str(p.dtype), n.rsplit(".", 1)[0]) for n, p in module.named_parameters()
                  if p.requires_grad and p.is_floating_point() and p.dtype.itemsize < 4})
    if low:
        dtypes = sorted({d for d, _ in low})
        names = [n for _, n in low][:6]
        raise ValueError(f"precision={precision} updates the weights in their stored dtype, but {len(low)} trainable "
                         f"module(s) hold {dtypes} parameters (e.g. {names}): AdamW's small updates would round "
                         "away. Load the weights in fp32 (model.backbone.dtype=float32) and let the precision "
                         "setting compute in bf16.")
