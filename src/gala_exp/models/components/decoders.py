"""Decoders of the latent action model: predict the other frame of a transition from one frame and the latent.

- :class:`VisualDecoder`: start patch features + visual latent -> predicted goal features, by regression against
  stop-gradient encoder features of the goal (docs/design.md §8). MSE by default (``loss="smooth_l1"`` optional),
  averaged over patches and channels per view; it predicts a residual on the start features, zero-initialised, so it
  starts as the copy-the-start baseline and any gain over that baseline is carried by the latent.
- :class:`PointOffsetDecoder`: start cloud + its encoder tokens + geometric latent -> predicted goal cloud, as
  per-point offsets of the start cloud (zero-initialised, so again it starts at the copy baseline); trained by the
  Chamfer distance (App. E-a, coefficient 1.0), masked by validity.
- :class:`FoldingDecoder`: a code alone -> a cloud (OPFA's per-frame autoencoder has no start cloud to offset): a
  learned template of N points folded twice by code-conditioned (FiLM) MLPs.
- :class:`ResidualMLPDecoder`: a start vector (keypoints, native joints) + latent -> predicted goal vector.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gala_exp.models.components.transformer import Block, make_mlp

__all__ = ["FoldingDecoder", "PointOffsetDecoder", "ResidualMLPDecoder", "VisualDecoder", "fibonacci_sphere"]


def _zero_last(seq: nn.Module) -> nn.Module:
    """Zero the last Linear of ``seq``: the decoder then starts as "predict the start" (the copy baseline)."""
    last = [m for m in seq.modules() if isinstance(m, nn.Linear)][-1]
    nn.init.zeros_(last.weight)
    nn.init.zeros_(last.bias)
    return seq


class VisualDecoder(nn.Module):
    """Predict goal patch features from start patch features and the visual latent.

    Sequence: ``[latent tokens (Q) | start patch tokens of every view (V * P)]`` through pre-LN blocks; invalid views
    are never attended to. Output: ``start + head(tokens)`` per patch.

    Args:
        feature_dim: F, the visual encoder's token width (``visual_encoder.out_dim``).
        num_views: V view slots (a learned embedding each).
        dim, depth, num_heads, mlp_ratio: the decoder transformer.
        loss: ``"mse"`` or ``"smooth_l1"`` (beta 1) for :meth:`error`.
        film: also modulate every patch token by FiLM from ``LayerNorm(vec(latent))`` (off by default: the latent
            enters only as Q extra tokens; the FiLM MLP's last layer starts at zero). Why: attention may leave Q latent
            tokens among V * P patch tokens unread, and the shuffled-codes diagnostic then matches the own-codes error;
            FiLM puts the latent on every patch.
        num_latent_tokens: Q (only used by ``film``).

    ``forward(start (B, V, P, F), view_mask (B, V) bool, latent (B, Q, dim)) -> (B, V, P, F)``.
    """

    def __init__(
        self,
        feature_dim: int,
        num_views: int = 1,
        dim: int = 128,
        depth: int = 2,
        num_heads: int = 4,
        mlp_ratio: float = 4.0,
        loss: str = "mse",
        film: bool = False,
        num_latent_tokens: int = 4,
    ) -> None:
        super().__init__()
        self.num_latent_tokens = num_latent_tokens
        # Zero-initialised (adaLN-zero style): FiLM starts as the identity, so it cannot perturb the patch tokens
        # before the latent means something (a randomly initialised FiLM measured worse than the copy baseline).
        self.film = _zero_last(nn.Sequential(nn.LayerNorm(num_latent_tokens * dim),
                                             make_mlp([num_latent_tokens * dim, 2 * dim, 2 * dim]))) if film else None
        if loss not in ("mse", "smooth_l1"):
            raise ValueError(f"loss must be 'mse' or 'smooth_l1', got {loss!r}")
        self.loss = loss
        self.num_views = num_views
        self.in_proj = nn.Linear(feature_dim, dim)
        self.view_embed = nn.Parameter(torch.empty(num_views, dim))
        self.latent_embed = nn.Parameter(torch.empty(dim))  # tells latent tokens from patch tokens
        nn.init.trunc_normal_(self.view_embed, std=0.02)
        nn.init.trunc_normal_(self.latent_embed, std=0.02)
        self.blocks = nn.ModuleList(Block(dim, num_heads, mlp_ratio=mlp_ratio, eps=1e-5) for _ in range(depth))
        self.head = _zero_last(nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, feature_dim)))

    def forward(self, start: Tensor, view_mask: Tensor, latent: Tensor) -> Tensor:
        B, V, P, Fd = start.shape
        if V != self.num_views:
            raise ValueError(f"decoder built for {self.num_views} views, got {V}")
        Q = latent.shape[1]
        x = (self.in_proj(start) + self.view_embed[:, None]).reshape(B, V * P, -1)
        if self.film is not None:
            if Q != self.num_latent_tokens:
                raise ValueError(f"decoder built for {self.num_latent_tokens} latent tokens, got {Q}")
            scale, shift = self.film(latent.flatten(1)).chunk(2, dim=-1)
            x = x * (1 + scale[:, None]) + shift[:, None]
        seq = torch.cat([latent + self.latent_embed, x], dim=1)
        key_valid = torch.cat([view_mask.new_ones(B, Q), view_mask.repeat_interleave(P, dim=1)], dim=1)
        eye = torch.eye(Q + V * P, dtype=torch.bool, device=start.device)
        attn_mask = key_valid[:, None, :] | eye[None]
        for block in self.blocks:
            seq = block(seq, attn_mask)
        return start + self.head(seq[:, Q:]).reshape(B, V, P, Fd)

    def error(self, pred: Tensor, target: Tensor, view_mask: Tensor) -> Tensor:
        """Per-view regression error (B, V): mean over patches and channels; 0 where ``view_mask`` is False."""
        if self.loss == "mse":
            err = (pred - target).pow(2)
        else:
            err = F.smooth_l1_loss(pred, target, reduction="none", beta=1.0)
        err = err.mean(dim=(-2, -1))
        return torch.where(view_mask, err, torch.zeros_like(err))


class PointOffsetDecoder(nn.Module):
    """Predicted goal cloud = start cloud + per-point offsets conditioned on the latent (FiLM).

    Per point: ``h = MLP(xyz)``; ``h = h * (1 + scale) + shift`` with (scale, shift) from the flattened latent, the
    flattened start-cloud tokens and a hand embedding (a shared bimanual latent is decoded once per hand); then
    ``offset = MLP([h, max_points(h)])``.

    Args:
        token_dim: width of the point-encoder tokens; num_tokens: T of those tokens.
        latent_dim, num_latent_tokens: the latent (Q, D).
        hidden: per-point width.
        num_hands: size of the hand embedding.
        use_start_tokens: condition on the start-cloud tokens (the default). False: the FiLM condition is the latent
            and the hand only, so whatever the start tokens could tell about the goal must come through the latent
            (the start coordinates still enter through the per-point MLP).
        latent_norm: LayerNorm the flattened latent before the condition MLP (off by default). Codes of a young
            codebook are near each other and small next to the start tokens; normalising puts the latent's
            differences at unit scale.

    ``forward(start (M, N, 3), start_tokens (M, T, token_dim), latent (M, Q, D), hand (M,) int64) -> (M, N, 3)``.
    """

    def __init__(
        self,
        token_dim: int,
        num_tokens: int,
        latent_dim: int = 128,
        num_latent_tokens: int = 4,
        hidden: int = 128,
        num_hands: int = 2,
        use_start_tokens: bool = True,
        latent_norm: bool = False,
    ) -> None:
        super().__init__()
        self.use_start_tokens = bool(use_start_tokens)
        self.hand_embed = nn.Embedding(num_hands, hidden)
        self.latent_norm = nn.LayerNorm(num_latent_tokens * latent_dim) if latent_norm else None
        cond_in = num_latent_tokens * latent_dim + (num_tokens * token_dim if use_start_tokens else 0) + hidden
        self.cond = make_mlp([cond_in, 2 * hidden, 2 * hidden])
        self.point_in = make_mlp([3, hidden, hidden])
        self.point_out = _zero_last(nn.Sequential(nn.GELU(), make_mlp([2 * hidden, hidden, 3])))

    def forward(self, start: Tensor, start_tokens: Tensor, latent: Tensor, hand: Tensor) -> Tensor:
        lat = latent.flatten(1)
        if self.latent_norm is not None:
            lat = self.latent_norm(lat)
        parts = [lat, start_tokens.flatten(1)] if self.use_start_tokens else [lat]
        cond = torch.cat([*parts, self.hand_embed(hand)], dim=-1)
        scale, shift = self.cond(cond).chunk(2, dim=-1)
        h = self.point_in(start) * (1 + scale[:, None]) + shift[:, None]
        g = h.amax(dim=1, keepdim=True).expand_as(h)
        return start + self.point_out(torch.cat([h, g], dim=-1))


def fibonacci_sphere(n: int, radius: float = 1.0) -> Tensor:
    """n near-uniform points on a sphere (n, 3), deterministic."""
    i = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1.0 - 2.0 * i / n
    r = (1.0 - z * z).clamp_min(0).sqrt()
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return (torch.stack([r * phi.cos(), r * phi.sin(), z], dim=1) * radius).float()


class FoldingDecoder(nn.Module):
    """A code -> a cloud of N points: a learned template (initialised on a sphere of ``template_radius``) folded
    twice, each fold a per-point MLP modulated by FiLM parameters from the code.

    ``forward(code (M, code_dim)) -> (M, N, 3)``.
    """

    def __init__(self, code_dim: int, num_points: int, hidden: int = 128, template_radius: float = 1.0) -> None:
        super().__init__()
        self.num_points = num_points
        self.template = nn.Parameter(fibonacci_sphere(num_points, template_radius))
        self.cond = make_mlp([code_dim, 2 * hidden, 4 * hidden])
        self.fold1_in = make_mlp([3, hidden, hidden])
        self.fold1_out = nn.Sequential(nn.GELU(), make_mlp([hidden, hidden, 3]))
        self.fold2_in = make_mlp([3, hidden, hidden])
        self.fold2_out = nn.Sequential(nn.GELU(), make_mlp([hidden, hidden, 3]))

    def forward(self, code: Tensor) -> Tensor:
        s1, b1, s2, b2 = self.cond(code).chunk(4, dim=-1)
        t = self.template[None].expand(code.shape[0], -1, -1).to(code.dtype)
        x = t + self.fold1_out(self.fold1_in(t) * (1 + s1[:, None]) + b1[:, None])
        return x + self.fold2_out(self.fold2_in(x) * (1 + s2[:, None]) + b2[:, None])


class ResidualMLPDecoder(nn.Module):
    """Predicted goal vector = start vector + MLP([start, vec(latent), cond]) (zero-initialised output).

    ``forward(start (M, X), latent (M, Q, D), cond (M, C) | None) -> (M, X)``.
    """

    def __init__(
        self, in_dim: int, latent_dim: int = 128, num_latent_tokens: int = 4, cond_dim: int = 0, hidden: int = 256
    ) -> None:
        super().__init__()
        self.cond_dim = cond_dim
        self.net = _zero_last(make_mlp([in_dim + num_latent_tokens * latent_dim + cond_dim, hidden, hidden, in_dim]))

    def forward(self, start: Tensor, latent: Tensor, cond: Tensor | None = None) -> Tensor:
        parts = [start, latent.flatten(1)]
        if self.cond_dim:
            parts.append(cond)
        return start + self.net(torch.cat(parts, dim=-1))
