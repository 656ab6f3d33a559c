"""Masked, memory-bounded symmetric Chamfer distance (the point-cloud reconstruction loss of App. E-a).

Convention: the **sum of the two directional means of squared nearest-neighbour distances**::

    CD(a, b) = 1/N Σ_i min_j |a_i - b_j|²  +  1/M Σ_j min_i |b_j - a_i|²

(no square root, no factor 1/2), per sample, then reduced over the valid samples.

Memory: the nearest-neighbour search runs without autograd, once per direction, over chunks of ``chunk_size``
query rows. Each step materialises one (B, chunk, M) block of squared distances (a single batched matrix product of
lifted coordinates) and keeps only its row minima, so the peak extra memory is one block of at most
``B * chunk_size * max(N, M)`` floats (float32 at least; on the CPU the block is also split along the batch to stay
in cache) plus O(B (N + M)) indices, instead of the ``B * N * M`` matrix of ``torch.cdist``, which autograd then
keeps alive for the backward pass next to its gradient. B=64, N=M=1024, chunk 256: at most 64 MiB per block vs
256 MiB per full matrix. The loss is then recomputed with autograd on the selected pairs only,
``|a_i - b_nn(i)|²``, which is exactly the gradient of the min (away from ties, where the min is not
differentiable anyway).
"""

from __future__ import annotations

import torch

__all__ = ["chamfer_distance", "nearest_neighbors"]

_REDUCTIONS = ("mean", "sum", "none")


#: On the CPU a distance block is also split along the batch so that it holds at most this many entries (4 MiB of
#: float32): blocks that stay in cache make the search ~3x faster than one (64, 256, 1024) block. Other devices take
#: the whole batch per block.
_CPU_BLOCK_ELEMENTS = 1 << 20


def _lifted(x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Lift (B, N, D) and (B, M, D) to D + 2 dims so that one matrix product gives squared distances:
    ``[-2x, 1, |x|²] · [y, |y|², 1] = |x - y|²``."""
    x2 = x.pow(2).sum(dim=-1, keepdim=True)
    y2 = y.pow(2).sum(dim=-1, keepdim=True)
    return torch.cat((-2.0 * x, torch.ones_like(x2), x2), dim=-1), torch.cat((y, y2, torch.ones_like(y2)), dim=-1)


def _argmin_rows(x: torch.Tensor, y: torch.Tensor, chunk_size: int) -> torch.Tensor:
    """(B, N) index of the nearest y for every x, one (b, chunk, M) block of squared distances at a time."""
    B, N, _ = x.shape
    M = y.shape[1]
    xl, yl = _lifted(x, y)
    yt = yl.transpose(1, 2)
    out = torch.empty(B, N, dtype=torch.long, device=x.device)
    group = max(1, _CPU_BLOCK_ELEMENTS // (min(chunk_size, N) * M)) if x.device.type == "cpu" else B
    for g in range(0, B, group):
        for start in range(0, N, chunk_size):
            block = torch.bmm(xl[g : g + group, start : start + chunk_size], yt[g : g + group])
            # min(dim=-1) returns the first minimal index, and is faster than argmin on the CPU.
            out[g : g + group, start : start + chunk_size] = block.min(dim=-1).indices
    return out


@torch.no_grad()
def nearest_neighbors(
    a: torch.Tensor, b: torch.Tensor, chunk_size: int = 256
) -> tuple[torch.Tensor, torch.Tensor]:
    """Indices of nearest neighbours (squared Euclidean distance) in both directions, chunked.

    Args:
        a: (B, N, D); b: (B, M, D).
        chunk_size: query rows per distance block; a block holds at most B * chunk_size * max(N, M) entries.

    Returns:
        nn_ab: (B, N) int64, index into b of each a_i's nearest point; nn_ba: (B, M) int64, the reverse.
        Ties go to the lowest index.
    """
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
    # The search needs more precision than bf16/fp16 and must not be autocast down to it; and since
    # |x|² + |y|² - 2 x·y cancels digits far from the origin, both clouds are first moved to a common centre.
    dtype = torch.promote_types(a.dtype, torch.float32)
    with torch.autocast(device_type=a.device.type, enabled=False):
        centre = a.mean(dim=1, keepdim=True, dtype=dtype)
        a = a.to(dtype) - centre
        b = b.to(dtype) - centre
        return _argmin_rows(a, b, chunk_size), _argmin_rows(b, a, chunk_size)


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
        chunk_size: query rows per distance block during the search (peak <= B * chunk_size * max(N, M) floats).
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
        keep = mask.to(a.device).nonzero().squeeze(-1)  # one host sync on accelerators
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
