"""Transformer building blocks and the stage-1 spatio-temporal latent-action transformer (docs/design.md §8).

Standard pre-LN ViT blocks; their sub-module names (``norm1``, ``attn.qkv``, ``attn.proj``, ``ls1.gamma``,
``mlp.fc1`` / ``mlp.w12`` ...) are those of the official DINOv2 checkpoints, so :class:`~.visual.DINOv2` is built from
the same :class:`Block` and loads those state dicts strictly.

The latent-action transformer reads one sequence per transition::

    [ image tokens (start, goal) | geometric tokens (start, goal, per hand) | 4 visual queries | 4 queries per stream ]
      + time embedding (start | goal) + stream embedding (visual | geometric stream s)      queries: stream only

and returns the query outputs, one (Q, D) latent per stream. Which token may attend to which is a block mask over
streams (*reading*, configurable): every token attends to the valid tokens of its own stream, and, with
``cross_modal=True``, geometric tokens also read the image tokens (one way, so the visual latent stays vision-only
and per-hand streams stay per hand). Invalid tokens (missing views or hands) are never attended to.
"""

from __future__ import annotations

import itertools

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = [
    "Attention",
    "Block",
    "CrossAttention",
    "LayerScale",
    "Mlp",
    "SpatioTemporalTransformer",
    "SwiGLUFFN",
    "make_mlp",
]


def make_mlp(sizes: list[int] | tuple[int, ...]) -> nn.Sequential:
    """``Linear -> LayerNorm -> GELU`` between consecutive ``sizes``; the last layer is a bare Linear.

    LayerNorm, not BatchNorm, so that no statistic is shared across samples (masked entries stay inert).
    """
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(itertools.pairwise(sizes)):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers += [nn.LayerNorm(b), nn.GELU()]
    return nn.Sequential(*layers)


class Attention(nn.Module):
    """Multi-head self-attention with a fused ``qkv`` projection (DINOv2 naming).

    ``forward(x (B, L, D), attn_mask (B, L, L) bool | None) -> (B, L, D)``; ``attn_mask[b, i, j]`` True lets query i
    read key j. Every row must allow at least one key (callers keep the diagonal).
    """

    def __init__(self, dim: int, num_heads: int, *, qkv_bias: bool = True, proj_bias: bool = True) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"dim {dim} is not divisible by num_heads {num_heads}")
        self.num_heads = num_heads
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim, bias=proj_bias)

    def forward(self, x: Tensor, attn_mask: Tensor | None = None) -> Tensor:
        B, L, D = x.shape
        qkv = self.qkv(x).reshape(B, L, 3, self.num_heads, D // self.num_heads).permute(2, 0, 3, 1, 4)
        mask = attn_mask[:, None] if attn_mask is not None else None  # broadcast over heads
        out = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2], attn_mask=mask)
        return self.proj(out.transpose(1, 2).reshape(B, L, D))


class CrossAttention(nn.Module):
    """Multi-head cross-attention: ``forward(q (B, Q, D), kv (B, L, Dkv), key_mask (B, L) bool | None) -> (B, Q, D)``.

    Used for attention pooling (learned queries over a set); the result does not depend on the order of ``kv``.
    ``key_mask`` False keys are ignored; a row with no valid key returns the projection of zeros (never NaN).
    """

    def __init__(self, dim: int, kv_dim: int, num_heads: int) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"dim {dim} is not divisible by num_heads {num_heads}")
        self.num_heads = num_heads
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(kv_dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, q: Tensor, kv: Tensor, key_mask: Tensor | None = None) -> Tensor:
        B, Q, D = q.shape
        L, H = kv.shape[1], self.num_heads
        qh = self.q(q).reshape(B, Q, H, D // H).transpose(1, 2)
        k, v = self.kv(kv).reshape(B, L, 2, H, D // H).permute(2, 0, 3, 1, 4)
        mask = None
        if key_mask is not None:
            # A sample without any valid key would give an all -inf row (NaN); let it read everything, then zero it.
            empty = ~key_mask.any(dim=1)
            mask = (key_mask | empty[:, None])[:, None, None, :]
        out = F.scaled_dot_product_attention(qh, k, v, attn_mask=mask).transpose(1, 2).reshape(B, Q, D)
        if key_mask is not None:
            out = torch.where(empty[:, None, None], torch.zeros_like(out), out)
        return self.proj(out)


class Mlp(nn.Module):
    """``fc1 -> GELU -> fc2`` (DINOv2's ``Mlp``)."""

    def __init__(self, dim: int, hidden: int, *, bias: bool = True) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden, bias=bias)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, dim, bias=bias)

    def forward(self, x: Tensor) -> Tensor:
        return self.fc2(self.act(self.fc1(x)))


class SwiGLUFFN(nn.Module):
    """SwiGLU feed-forward with DINOv2's fused layout: ``w12`` (gate and value in one matrix), then ``w3``.

    ``hidden`` is the nominal MLP width (``mlp_ratio * dim``); like DINOv2's ``SwiGLUFFNFused`` it is scaled by 2/3 and
    rounded up to a multiple of 8, which keeps the parameter count of a plain MLP.
    """

    def __init__(self, dim: int, hidden: int, *, bias: bool = True) -> None:
        super().__init__()
        hidden = (int(hidden * 2 / 3) + 7) // 8 * 8
        self.w12 = nn.Linear(dim, 2 * hidden, bias=bias)
        self.w3 = nn.Linear(hidden, dim, bias=bias)

    def forward(self, x: Tensor) -> Tensor:
        gate, value = self.w12(x).chunk(2, dim=-1)
        return self.w3(F.silu(gate) * value)


class LayerScale(nn.Module):
    """Per-channel residual scale ``x * gamma`` (CaiT / DINOv2)."""

    def __init__(self, dim: int, init_value: float) -> None:
        super().__init__()
        self.gamma = nn.Parameter(torch.full((dim,), float(init_value)))

    def forward(self, x: Tensor) -> Tensor:
        return x * self.gamma


class Block(nn.Module):
    """Pre-LN transformer block: ``x + ls1(attn(norm1(x)))``, then ``x + ls2(mlp(norm2(x)))``.

    Args:
        ffn: ``"mlp"`` or ``"swiglu"``.
        layerscale_init: initial LayerScale value, ``None`` for none (then no ``ls*.gamma`` parameters exist).
        eps: LayerNorm epsilon (DINOv2 uses 1e-6).
    """

    def __init__(
        self,
        dim: int,
        num_heads: int,
        *,
        mlp_ratio: float = 4.0,
        qkv_bias: bool = True,
        ffn: str = "mlp",
        layerscale_init: float | None = None,
        eps: float = 1e-6,
    ) -> None:
        super().__init__()
        if ffn not in ("mlp", "swiglu"):
            raise ValueError(f"ffn must be 'mlp' or 'swiglu', got {ffn!r}")
        hidden = int(dim * mlp_ratio)
        self.norm1 = nn.LayerNorm(dim, eps=eps)
        self.attn = Attention(dim, num_heads, qkv_bias=qkv_bias)
        self.ls1 = LayerScale(dim, layerscale_init) if layerscale_init else nn.Identity()
        self.norm2 = nn.LayerNorm(dim, eps=eps)
        self.mlp = Mlp(dim, hidden) if ffn == "mlp" else SwiGLUFFN(dim, hidden)
        self.ls2 = LayerScale(dim, layerscale_init) if layerscale_init else nn.Identity()

    def forward(self, x: Tensor, attn_mask: Tensor | None = None) -> Tensor:
        x = x + self.ls1(self.attn(self.norm1(x), attn_mask))
        return x + self.ls2(self.mlp(self.norm2(x)))


class SpatioTemporalTransformer(nn.Module):
    """Learned query tokens over the start/goal tokens of one transition -> one latent per stream.

    Stream 0 is the visual stream; streams 1..S are geometric (S = 1 for a shared bimanual latent, 2 for per-hand
    streams, 0 without geometry). Each geometric stream gets the same ``num_geometric_queries`` learned queries, told
    apart by the stream embedding.

    Args:
        dim: token and latent dimension (Table VI: 128).
        depth, num_heads, mlp_ratio: the pre-LN blocks (*reading*: the appendix gives no depth).
        num_visual_queries, num_geometric_queries: latent action tokens per stream (Table VI: 4 and 4).
        max_geometric_streams: how many geometric streams the stream embedding has room for.
        cross_modal: geometric tokens and queries may also attend to the image tokens (one way).
        motion_tokens: also feed the motion explicitly: one extra token per start/goal token pair,
            ``LayerNorm(goal - start)`` with a third time embedding, in the pair's stream. Off (the paper's
            encoder) by default. Why: start and goal tokens of a short transition are nearly equal, so the
            queries' outputs hardly differ across samples; the normalised difference carries the motion (and its
            sign, so a time-reversed pair reads differently) at unit scale.
    """

    def __init__(
        self,
        dim: int = 128,
        depth: int = 4,
        num_heads: int = 4,
        mlp_ratio: float = 4.0,
        num_visual_queries: int = 4,
        num_geometric_queries: int = 4,
        max_geometric_streams: int = 2,
        cross_modal: bool = False,
        motion_tokens: bool = False,
    ) -> None:
        super().__init__()
        self.dim = dim
        self.motion_tokens = bool(motion_tokens)
        self.num_visual_queries = num_visual_queries
        self.num_geometric_queries = num_geometric_queries
        self.max_geometric_streams = max_geometric_streams
        self.cross_modal = cross_modal
        self.time_embed = nn.Parameter(torch.empty(3 if motion_tokens else 2, dim))  # start | goal (| motion)
        self.motion_norm = nn.LayerNorm(dim) if motion_tokens else None
        self.stream_embed = nn.Parameter(torch.empty(1 + max_geometric_streams, dim))  # modality and hand stream
        self.visual_queries = nn.Parameter(torch.empty(num_visual_queries, dim))
        self.geometric_queries = nn.Parameter(torch.empty(num_geometric_queries, dim))
        for p in (self.time_embed, self.stream_embed, self.visual_queries, self.geometric_queries):
            nn.init.trunc_normal_(p, std=0.02)
        self.blocks = nn.ModuleList(Block(dim, num_heads, mlp_ratio=mlp_ratio, eps=1e-5) for _ in range(depth))
        self.norm = nn.LayerNorm(dim)
        # Pre-quantisation projections, one per modality.
        self.visual_head = nn.Linear(dim, dim)
        self.geometric_head = nn.Linear(dim, dim)

    def attention_mask(self, key_valid: Tensor, stream: Tensor) -> Tensor:
        """(B, L, L) bool: may token i read token j. ``key_valid`` (B, L) bool, ``stream`` (L,) int64."""
        same = stream[:, None] == stream[None, :]
        if self.cross_modal:
            same = same | ((stream[:, None] > 0) & (stream[None, :] == 0))
        eye = torch.eye(stream.numel(), dtype=torch.bool, device=stream.device)
        # The diagonal keeps every row non-empty (an invalid token reads itself; nobody reads it).
        return (same[None] & key_valid[:, None, :]) | eye[None]

    def _with_motion(self, tokens: Tensor, mask: Tensor, time: Tensor, stream: Tensor):
        """Append ``LayerNorm(goal - start)`` tokens (time index 2). The i-th start token of the sequence pairs with
        its i-th goal token (the layout the module builds); -> tokens (B, L + L0, D), mask, time, stream."""
        i0, i1 = (time == 0).nonzero().squeeze(1), (time == 1).nonzero().squeeze(1)
        if i0.numel() != i1.numel() or not bool((stream[i0] == stream[i1]).all()):
            raise ValueError("motion_tokens needs as many start as goal tokens, paired in order within each stream")
        diff = self.motion_norm(tokens[:, i1] - tokens[:, i0])
        return (torch.cat([tokens, diff], 1), torch.cat([mask, mask[:, i0] & mask[:, i1]], 1),
                torch.cat([time, torch.full_like(time[i0], 2)]), torch.cat([stream, stream[i0]]))

    def forward(
        self,
        tokens: Tensor,
        mask: Tensor,
        time: Tensor,
        stream: Tensor,
        *,
        visual: bool,
        num_geometric_streams: int,
    ) -> tuple[Tensor | None, Tensor | None]:
        """Run the queries over one transition.

        Args:
            tokens: (B, L, D) context tokens (image and geometric), already projected to ``dim``.
            mask: (B, L) bool, True for valid tokens.
            time: (L,) int64 in {0, 1}: start or goal frame of the transition.
            stream: (L,) int64: 0 for image tokens, s in 1..S for tokens of geometric stream s.
            visual: whether to emit the visual latent.
            num_geometric_streams: S.

        Returns:
            visual latent (B, Qv, D) or None; geometric latents (B, S, Qg, D) or None. Pre-quantisation.
        """
        B, L, D = tokens.shape
        S = num_geometric_streams
        if S > self.max_geometric_streams:
            raise ValueError(f"{S} geometric streams but max_geometric_streams={self.max_geometric_streams}")
        if L and (int(stream.max()) > S or int(stream.min()) < 0):
            raise ValueError(f"token streams must lie in 0..{S}, got {stream.unique().tolist()}")
        if self.motion_tokens:
            tokens, mask, time, stream = self._with_motion(tokens, mask, time, stream)
            L = tokens.shape[1]
        x = tokens + self.time_embed[time] + self.stream_embed[stream]
        q_parts, q_stream = [], []
        if visual:
            q_parts.append(self.visual_queries + self.stream_embed[0])
            q_stream.append(torch.zeros(self.num_visual_queries, dtype=torch.long, device=tokens.device))
        for s in range(1, S + 1):
            q_parts.append(self.geometric_queries + self.stream_embed[s])
            q_stream.append(torch.full((self.num_geometric_queries,), s, dtype=torch.long, device=tokens.device))
        if not q_parts:
            return None, None
        queries = torch.cat(q_parts).to(x.dtype)
        x = torch.cat([x, queries[None].expand(B, -1, -1)], dim=1)
        all_stream = torch.cat([stream, *q_stream])
        key_valid = torch.cat([mask, mask.new_ones(B, queries.shape[0])], dim=1)
        attn_mask = self.attention_mask(key_valid, all_stream)
        for block in self.blocks:
            x = block(x, attn_mask)
        out = self.norm(x[:, L:])
        vis = geo = None
        if visual:
            vis = self.visual_head(out[:, : self.num_visual_queries])
            out = out[:, self.num_visual_queries:]
        if S:
            geo = self.geometric_head(out).reshape(B, S, self.num_geometric_queries, D)
        return vis, geo
