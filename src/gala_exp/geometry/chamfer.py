"""Masked, memory-bounded symmetric Chamfer distance (the point-cloud reconstruction loss of App. E-a).

Convention: the **sum of the two directional means of squared nearest-neighbour distances**::

    CD(a, b) = 1/N Σ_i min_j |a_i - b_j|²  +  1/M Σ_j min_i |b_j - a_i|²

(no square root, no factor 1/2), per sample, then reduced over the valid samples.

Memory: the nearest-neighbour search runs without autograd over chunks of ``chunk_size`` rows of ``a``; each chunk
materialises one (B, chunk, M) distance block and updates a running (B, M) column minimum, so the peak extra
memory is one block of ``B * chunk_size * M`` floats (float32 at least; plus O(B (N + M)) for indices and minima) instead of the
``B * N * M`` of ``torch.cdist`` (which autograd then keeps alive for the backward pass). The loss is then recomputed
with autograd on the selected pairs only, ``|a_i - b_nn(i)|²``, which is exactly the gradient of the min (away from
ties, where the min has no gradient anyway). B=64, N=M=1024, chunk 256: 64 MiB of float32 per block vs 256 MiB
for the full matrix (and cdist's autograd graph holds more).
"""

from __future__ import annotations

import torch

__all__ = ["chamfer_distance", "nearest_neighbors"]

_REDUCTIONS = ("mean", "sum", "none")


@torch.no_grad()
def nearest_neighbors(
    a: torch.Tensor, b: torch.Tensor, chunk_size: int = 256
) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices of nearest neighbours in both directions, chunked over the rows of ``a``.

    Args:
        a: (B, N, D); b: (B, M, D).
        chunk_size: rows of ``a`` per distance block.

    Returns:
        nn_ab: (B, N) int64, index into b of each a_i's nearest point; nn_ba: (B, M) int64, the reverse.
        Ties go to the lowest index.
    """
    # The search needs more precision than bf16/fp16 and must not be autocast down to it: squared distances by
    # the expansion |x|² + |y|² - 2 x·y lose digits, so compute in >= float32 and about a common centre.
    dtype = torch.promote_types(a.dtype, torch.float32)
    with torch.autocast(device_type=a.device.type, enabled=False):
        centre = a.mean(dim=1, keepdim=True, dtype=dtype)
        a = a.to(dtype) - centre
        b = b.to(dtype) - centre
        B, N, _ = a.shape
        M = b.shape[1]
        a2 = a.pow(2).sum(dim=-1)  # (B, N)
        b2 = b.pow(2).sum(dim=-1)  # (B, M)
        bt = b.transpose(1, 2)
        nn_ab = torch.empty(B, N, dtype=torch.long, device=a.device)
        best_ba = torch.full((B, M), float("inf"), dtype=dtype, device=a.device)
        nn_ba = torch.zeros(B, M, dtype=torch.long, device=a.device)
        for start in range(0, N, chunk_size):
            stop = min(start + chunk_size, N)
            # (B, c, M) squared distances |a|² + |b|² - 2 a·b, built in place: one block alive at a time.
            block = torch.bmm(a[:, start:stop], bt).mul_(-2.0).add_(a2[:, start:stop, None]).add_(b2[:, None, :])
            nn_ab[:, start:stop] = block.argmin(dim=2)
            col_val, col_idx = block.min(dim=1)  # (B, M)
            better = col_val < best_ba  # strict: earlier chunks win ties, as argmin over the whole column would
            best_ba = torch.where(better, col_val, best_ba)
            nn_ba = torch.where(better, col_idx + start, nn_ba)
    return nn_ab, nn_ba


def chamfer_distance(
    a: torch.Tensor,
    b: torch.Tensor,
    mask: torch.Tensor | None = None,
    *,
    chunk_size: int = 256,
    reduction: str = "mean",
) -> torch.Tensor:
    """Symmetric Chamfer distance between B pairs of point clouds, masked and memory-bounded.

    Args:
        a: (B, N, D) float (D = 3 for point clouds), e.g. the predicted goal cloud.
        b: (B, M, D) float, same dtype and device, e.g. the target goal cloud.
        mask: (B,) bool; False entries contribute nothing to the value or the gradient (they are never read, so
            even NaN there is harmless). ``None``: all valid.
        chunk_size: rows of ``a`` per distance block during the search (peak ~ B * chunk_size * M floats).
        reduction: ``"mean"`` over valid samples, ``"sum"`` over valid samples, or ``"none"``.

    Returns:
        ``"none"``: (B,) per-sample distances, 0 where masked. ``"mean"``/``"sum"``: a scalar; 0 when no sample is
        valid, still attached to the graph of ``a`` and ``b`` (its gradient is zero) so ``backward()`` works.
    """
    if not isinstance(a, torch.Tensor) or not isinstance(b, torch.Tensor):
        raise TypeError("a and b must be torch.Tensor")
    if a.ndim != 3 or b.ndim != 3:
        raise ValueError(f"a and b must have shape (B, N, D) and (B, M, D), got {tuple(a.shape)} and {tuple(b.shape)}")
    if a.shape[0] != b.shape[0] or a.shape[2] != b.shape[2]:
        raise ValueError(f"a {tuple(a.shape)} and b {tuple(b.shape)} must agree in batch size and point dimension")
    if a.shape[1] == 0 or b.shape[1] == 0:
        raise ValueError(f"a and b need at least one point each, got {tuple(a.shape)} and {tuple(b.shape)}")
    if a.dtype != b.dtype or not a.is_floating_point():
        raise ValueError(f"a and b must share one floating dtype, got {a.dtype} and {b.dtype}")
    if a.device != b.device:
        raise ValueError(f"a and b must be on one device, got {a.device} and {b.device}")
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
    if reduction not in _REDUCTIONS:
        raise ValueError(f"reduction must be one of {_REDUCTIONS}, got {reduction!r}")
    B = a.shape[0]
    if mask is not None:
        if not isinstance(mask, torch.Tensor) or mask.shape != (B,) or mask.dtype != torch.bool:
            raise ValueError(f"mask must be a bool tensor of shape ({B},), got {getattr(mask, 'dtype', type(mask))} "
                             f"{tuple(getattr(mask, 'shape', ()))}")
        keep = mask.to(a.device).nonzero().squeeze(-1)
        # Only valid samples enter the computation: masked ones get exactly zero gradient and cannot leak NaN.
        av, bv = a.index_select(0, keep), b.index_select(0, keep)
    else:
        keep, av, bv = None, a, b

    if av.shape[0] == 0:
        per_valid = av.new_zeros(0)
    else:
        nn_ab, nn_ba = nearest_neighbors(av, bv, chunk_size)
        D = a.shape[2]
        b_nn = torch.gather(bv, 1, nn_ab[..., None].expand(-1, -1, D))  # (K, N, D)
        a_nn = torch.gather(av, 1, nn_ba[..., None].expand(-1, -1, D))  # (K, M, D)
        per_valid = (av - b_nn).pow(2).sum(-1).mean(-1) + (bv - a_nn).pow(2).sum(-1).mean(-1)  # (K,)

    # Zero, but connected to both inputs (an empty slice sums to 0 even when the inputs hold NaN), so that a batch
    # without a valid sample still yields a loss that backward() accepts, with zero gradient.
    empty_zero = a[:0].sum() + b[:0].sum()
    if reduction == "none":
        if keep is None:
            return per_valid
        # Scatter into zeros; an out-of-place index_copy keeps gradients flowing to the valid entries only.
        return torch.zeros(B, dtype=a.dtype, device=a.device).index_copy(0, keep, per_valid) + empty_zero
    if per_valid.numel() == 0:
        return empty_zero
    return per_valid.mean() if reduction == "mean" else per_valid.sum()
