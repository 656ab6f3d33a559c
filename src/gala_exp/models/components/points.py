"""Point-cloud encoders: one hand's cloud -> a few tokens.

Both encoders map ``points: (B, N, 3) float`` and an optional validity ``mask: (B,) bool`` to ``(B, T, out_dim)``
tokens, exactly zero for invalid clouds (App. A-c: missing hands contribute nothing). Invalid inputs are replaced by
zeros before any arithmetic, so whatever an invalid slot holds never reaches the output or the gradient.
No BatchNorm anywhere: batch statistics would mix invalid clouds into valid ones.

- :class:`PointNetEncoder`: a shared per-point MLP, a max/avg-pooled global feature, and T learned queries that
  attention-pool the per-point features. Invariant to the order of the points.
- :class:`PointTransformerEncoder`: Point-BERT/Point-MAE style patches — G centres by farthest-point sampling (or
  random in training), the k nearest points of each centre as a local patch (coordinates relative to the centre),
  a mini-PointNet per patch plus a positional MLP of the centre, a few transformer blocks over the G patch tokens,
  and the same attention pooling to T tokens. FPS starts from the point farthest from the centroid, so the result
  does not depend on the order of the points (up to ties).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from gala_exp.models.components.transformer import Block, CrossAttention, make_mlp

__all__ = ["PointNetEncoder", "PointTransformerEncoder", "farthest_point_sample", "knn_group"]


def _check_points(points: Tensor, mask: Tensor | None) -> tuple[Tensor, Tensor]:
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must be (B, N, 3), got {tuple(points.shape)}")
    B = points.shape[0]
    if mask is None:
        mask = torch.ones(B, dtype=torch.bool, device=points.device)
    elif mask.shape != (B,) or mask.dtype != torch.bool:
        raise ValueError(f"mask must be a ({B},) bool tensor, got {mask.dtype} {tuple(mask.shape)}")
    clean = torch.where(mask[:, None, None], points, torch.zeros((), dtype=points.dtype, device=points.device))
    return clean, mask


class _AttentionPool(nn.Module):
    """T learned queries cross-attend to a set of features, plus the set's global feature: (B, L, C) -> (B, T, D)."""

    def __init__(self, in_dim: int, global_dim: int, out_dim: int, num_tokens: int, num_heads: int) -> None:
        super().__init__()
        self.queries = nn.Parameter(torch.empty(num_tokens, out_dim))
        nn.init.trunc_normal_(self.queries, std=0.02)
        self.attn = CrossAttention(out_dim, in_dim, num_heads)
        self.global_proj = nn.Linear(global_dim, out_dim)
        self.norm = nn.LayerNorm(out_dim)

    def forward(self, feats: Tensor, global_feat: Tensor) -> Tensor:
        q = self.queries[None].expand(feats.shape[0], -1, -1).to(feats.dtype)
        return self.norm(self.attn(q, feats) + self.global_proj(global_feat)[:, None])


def _pool(feats: Tensor, pooling: str) -> Tensor:
    if pooling == "max":
        return feats.amax(dim=1)
    if pooling == "avg":
        return feats.mean(dim=1)
    return torch.cat([feats.amax(dim=1), feats.mean(dim=1)], dim=-1)


_POOLINGS = ("max", "avg", "max+avg")


class PointNetEncoder(nn.Module):
    """Shared per-point MLP -> global max/avg pool and T attention-pooled tokens.

    Args:
        out_dim: token dimension.
        hidden: widths of the per-point MLP (the last is the per-point feature width).
        num_tokens: T.
        pooling: ``"max"``, ``"avg"`` or ``"max+avg"`` for the global feature.
        num_heads: heads of the attention pooling.

    ``forward(points (B, N, 3), mask (B,) bool | None) -> (B, T, out_dim)``, zeros where ``mask`` is False.
    """

    def __init__(
        self,
        out_dim: int = 128,
        hidden: tuple[int, ...] | list[int] = (64, 128, 256),
        num_tokens: int = 8,
        pooling: str = "max",
        num_heads: int = 4,
    ) -> None:
        super().__init__()
        if pooling not in _POOLINGS:
            raise ValueError(f"pooling must be one of {_POOLINGS}, got {pooling!r}")
        hidden = list(hidden)
        self.point_mlp = make_mlp([3, *hidden])
        self.pooling = pooling
        gdim = hidden[-1] * (2 if pooling == "max+avg" else 1)
        self.pool = _AttentionPool(hidden[-1], gdim, out_dim, num_tokens, num_heads)
        self.out_dim = out_dim
        self.num_tokens = num_tokens

    def forward(self, points: Tensor, mask: Tensor | None = None) -> Tensor:
        points, mask = _check_points(points, mask)
        feats = self.point_mlp(points)  # (B, N, C)
        tokens = self.pool(feats, _pool(feats, self.pooling))
        return torch.where(mask[:, None, None], tokens, torch.zeros_like(tokens))


@torch.no_grad()
def farthest_point_sample(points: Tensor, num: int) -> Tensor:
    """Greedy farthest-point sampling. (B, N, 3) -> (B, num) int64 indices.

    The first centre is the point farthest from the centroid; each next one maximises the distance to the chosen
    set (ties: lowest index).
    """
    B, N, _ = points.shape
    if num > N:
        raise ValueError(f"cannot sample {num} centres from {N} points")
    idx = torch.empty(B, num, dtype=torch.long, device=points.device)
    centroid = points.mean(dim=1, keepdim=True)
    current = (points - centroid).pow(2).sum(-1).argmax(dim=1)  # order-independent start
    dist = torch.full((B, N), float("inf"), dtype=points.dtype, device=points.device)
    for i in range(num):
        idx[:, i] = current
        chosen = points[torch.arange(B, device=points.device), current]  # (B, 3)
        dist = torch.minimum(dist, (points - chosen[:, None]).pow(2).sum(-1))
        current = dist.argmax(dim=1)
    return idx


def knn_group(points: Tensor, centres: Tensor, k: int) -> Tensor:
    """Indices of the k nearest points of each centre. points (B, N, 3), centres (B, G, 3) -> (B, G, k) int64."""
    with torch.no_grad():
        d = torch.cdist(centres.float(), points.float())  # (B, G, N)
        return d.topk(k, dim=-1, largest=False).indices


class PointTransformerEncoder(nn.Module):
    """Patch-based point transformer (FPS centres + kNN patches + transformer + attention pooling).

    Args:
        out_dim: token dimension (also the transformer width).
        num_groups: G patches (centres).
        group_size: k points per patch.
        depth, num_heads, mlp_ratio: the transformer over patch tokens.
        num_tokens: T output tokens.
        centres: ``"fps"`` (deterministic) or ``"random"`` (random centres in training, FPS in eval).
        hidden: width of the per-patch mini-PointNet.

    ``forward(points (B, N, 3), mask (B,) bool | None) -> (B, T, out_dim)``, zeros where ``mask`` is False.
    """

    def __init__(
        self,
        out_dim: int = 128,
        num_groups: int = 32,
        group_size: int = 32,
        depth: int = 2,
        num_heads: int = 4,
        mlp_ratio: float = 4.0,
        num_tokens: int = 8,
        centres: str = "fps",
        hidden: int = 64,
    ) -> None:
        super().__init__()
        if centres not in ("fps", "random"):
            raise ValueError(f"centres must be 'fps' or 'random', got {centres!r}")
        self.num_groups, self.group_size, self.centres = num_groups, group_size, centres
        self.patch_mlp = make_mlp([3, hidden, out_dim])
        self.pos_mlp = make_mlp([3, hidden, out_dim])
        self.blocks = nn.ModuleList(Block(out_dim, num_heads, mlp_ratio=mlp_ratio, eps=1e-5) for _ in range(depth))
        self.norm = nn.LayerNorm(out_dim)
        self.pool = _AttentionPool(out_dim, out_dim, out_dim, num_tokens, num_heads)
        self.out_dim = out_dim
        self.num_tokens = num_tokens

    def _centre_indices(self, points: Tensor) -> Tensor:
        B, N, _ = points.shape
        if self.centres == "random" and self.training:
            return torch.rand(B, N, device=points.device).argsort(dim=1)[:, : self.num_groups]
        return farthest_point_sample(points, self.num_groups)

    def forward(self, points: Tensor, mask: Tensor | None = None) -> Tensor:
        points, mask = _check_points(points, mask)
        B, N, _ = points.shape
        if N < max(self.num_groups, self.group_size):
            raise ValueError(f"{N} points is fewer than num_groups={self.num_groups} / group_size={self.group_size}")
        batch = torch.arange(B, device=points.device)[:, None]
        centres = points[batch, self._centre_indices(points)]  # (B, G, 3)
        nbr = knn_group(points, centres, self.group_size)  # (B, G, k)
        local = points[batch[:, :, None], nbr] - centres[:, :, None]  # (B, G, k, 3), relative to the centre
        x = self.patch_mlp(local).amax(dim=2) + self.pos_mlp(centres)  # (B, G, D)
        for block in self.blocks:
            x = block(x)
        x = self.norm(x)
        tokens = self.pool(x, x.amax(dim=1))
        return torch.where(mask[:, None, None], tokens, torch.zeros_like(tokens))
