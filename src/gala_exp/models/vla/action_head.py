"""The stage-2 action head (docs/design.md §10): a GR00T-N1.5-style flow-matching DiT, in plain torch, with the module
names of the authors' released checkpoint (``action_head.*``: 314 state-dict keys, 1,078,721,536 parameters at the
released sizes).

::

    context (B, S, C) ── vlln (LayerNorm C) ── vl_self_attention (4 blocks, C = 32 x 64) ─────────────┐
    state (B, 128) ── state_encoder[emb] (128 -> 1024 -> 1536, ReLU) ──► state token (B, 1, W)       │
    x_t (B, H, 128), bucket (B,) ── action_encoder[emb] (W1, [., sin τ] W2 swish, W3) + position ──► (B, H, W)
                                                                                                     ▼
      [state token, future tokens (0), action tokens] ── DiT: 16 blocks (W = 32 heads x 48), AdaLayerNorm on the
      timestep; even blocks cross-attend to the context, odd blocks self-attend ── proj_out_1 (AdaLN) ──
      proj_out_2 (W -> 1024) ── action_decoder[emb] (1024 -> 1024 -> 128) ── last H positions: velocity (B, H, 128)

``[emb]``: per-embodiment weights, ``W[32, in, out]``, ``b[32, out]``, picked by ``embodiment_id``.

Flow matching (GR00T's convention, t = 1 is the data): t = (s - u) / s with u ~ Beta(1.5, 1), s = 0.999;
x_t = (1 - t) ε + t a; the network predicts the velocity a - ε from (x_t, bucket ⌊1000 t⌋); the loss is the MSE
over the valid action entries (``action_mask``). Inference: Euler from x_0 = ε over ``num_inference_timesteps``
(4) steps at t = 0, 1/4, 2/4, 3/4.

*Readings* (configurable, labelled in ``conf/model/vla/head/*.yaml``): padding positions of the context are masked
out of the VL self-attention and the cross-attention (``mask_context``; the GR00T code attends to them); the
dropout rates are GR00T N1.5's public config values (0.2), which the appendix does not give.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["AdaLayerNorm", "Attention", "BasicTransformerBlock", "CategorySpecificLinear", "CategorySpecificMLP",
           "DiT", "FeedForward", "FlowMatchingActionHead", "MultiEmbodimentActionEncoder", "SelfAttentionTransformer",
           "TimestepEncoder", "euler_integrate", "flow_matching_pair", "masked_mse", "sinusoidal_encoding",
           "timestep_projection"]


# ---------------------------------------------------------------------------------------------------- encodings
def timestep_projection(timesteps: Tensor, channels: int = 256, *, flip_sin_to_cos: bool = True,
                        shift: float = 1.0, max_period: float = 10000.0) -> Tensor:
    """(N,) timesteps -> (N, channels) sinusoids: frequencies exp(-ln(max_period) k / (channels/2 - shift)),
    k = 0 .. channels/2 - 1; [cos, sin] when ``flip_sin_to_cos`` (the DDPM / diffusers ``Timesteps`` convention)."""
    if timesteps.ndim != 1:
        raise ValueError(f"timesteps must be (N,), got {tuple(timesteps.shape)}")
    half = channels // 2
    k = torch.arange(half, dtype=torch.float32, device=timesteps.device)
    freqs = torch.exp(-math.log(max_period) * k / (half - shift))
    arg = timesteps.float()[:, None] * freqs[None]
    emb = torch.cat([torch.sin(arg), torch.cos(arg)], dim=-1)
    if flip_sin_to_cos:
        emb = torch.cat([emb[:, half:], emb[:, :half]], dim=-1)
    if channels % 2:
        emb = F.pad(emb, (0, 1))
    return emb


def sinusoidal_encoding(positions: Tensor, dim: int) -> Tensor:
    """(..., ) values -> (..., dim) [sin, cos] at frequencies exp(-ln(1e4) k / (dim/2)) (the action encoder's τ)."""
    half = dim // 2
    k = torch.arange(half, dtype=torch.float32, device=positions.device)
    arg = positions.float()[..., None] * torch.exp(-math.log(10000.0) * k / half)
    return torch.cat([torch.sin(arg), torch.cos(arg)], dim=-1)


# ---------------------------------------------------------------------------------------------------- blocks
class TimestepEmbedding(nn.Module):
    """Linear -> SiLU -> Linear (``linear_1``, ``linear_2``)."""

    def __init__(self, in_channels: int, dim: int) -> None:
        super().__init__()
        self.linear_1 = nn.Linear(in_channels, dim)
        self.act = nn.SiLU()
        self.linear_2 = nn.Linear(dim, dim)

    def forward(self, x: Tensor) -> Tensor:
        return self.linear_2(self.act(self.linear_1(x)))


class TimestepEncoder(nn.Module):
    """(B,) timestep buckets -> (B, dim): 256 sinusoidal channels (cos first, shift 1) -> ``timestep_embedder``."""

    def __init__(self, dim: int, channels: int = 256) -> None:
        super().__init__()
        self.channels = channels
        self.timestep_embedder = TimestepEmbedding(channels, dim)

    def forward(self, timesteps: Tensor) -> Tensor:
        proj = timestep_projection(timesteps, self.channels)
        return self.timestep_embedder(proj.to(self.timestep_embedder.linear_1.weight.dtype))


class AdaLayerNorm(nn.Module):
    """x -> LN(x) (1 + scale) + shift, (scale, shift) = Linear(SiLU(temb)) (LayerNorm without affine)."""

    def __init__(self, dim: int, eps: float = 1e-5) -> None:
        super().__init__()
        self.silu = nn.SiLU()
        self.linear = nn.Linear(dim, 2 * dim)
        self.norm = nn.LayerNorm(dim, eps=eps, elementwise_affine=False)

    def forward(self, x: Tensor, temb: Tensor) -> Tensor:
        scale, shift = self.linear(self.silu(temb)).chunk(2, dim=-1)
        return self.norm(x) * (1 + scale[:, None]) + shift[:, None]


class Attention(nn.Module):
    """Multi-head attention with biases on q/k/v/out (``to_q``, ``to_k``, ``to_v``, ``to_out.0``).

    ``context_dim``: width of the keys/values' source (None: the queries' own width, self-attention)."""

    def __init__(self, dim: int, heads: int, head_dim: int, context_dim: int | None = None,
                 dropout: float = 0.0) -> None:
        super().__init__()
        inner = heads * head_dim
        self.heads, self.head_dim = heads, head_dim
        self.is_cross = context_dim is not None
        kv_dim = dim if context_dim is None else context_dim
        self.to_q = nn.Linear(dim, inner)
        self.to_k = nn.Linear(kv_dim, inner)
        self.to_v = nn.Linear(kv_dim, inner)
        self.to_out = nn.ModuleList([nn.Linear(inner, dim), nn.Dropout(dropout)])

    def forward(self, x: Tensor, context: Tensor | None = None, key_mask: Tensor | None = None) -> Tensor:
        """x (B, T, dim); context (B, S, context_dim) for cross-attention; key_mask (B, S) bool, True = attend."""
        src = x if context is None else context
        B, T, _ = x.shape
        S = src.shape[1]
        q = self.to_q(x).view(B, T, self.heads, self.head_dim).transpose(1, 2)
        k = self.to_k(src).view(B, S, self.heads, self.head_dim).transpose(1, 2)
        v = self.to_v(src).view(B, S, self.heads, self.head_dim).transpose(1, 2)
        mask = None if key_mask is None else key_mask[:, None, None, :].to(torch.bool)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        out = out.transpose(1, 2).reshape(B, T, self.heads * self.head_dim)
        return self.to_out[1](self.to_out[0](out))


class GELUProjection(nn.Module):
    """Linear then GELU (tanh approximation): ``proj``."""

    def __init__(self, dim_in: int, dim_out: int) -> None:
        super().__init__()
        self.proj = nn.Linear(dim_in, dim_out)

    def forward(self, x: Tensor) -> Tensor:
        return F.gelu(self.proj(x), approximate="tanh")


class FeedForward(nn.Module):
    """``net`` = [GELU-tanh projection dim -> mult dim, Dropout, Linear back, (Dropout if ``final_dropout``)]."""

    def __init__(self, dim: int, mult: int = 4, dropout: float = 0.0, final_dropout: bool = False) -> None:
        super().__init__()
        inner = dim * mult
        layers: list[nn.Module] = [GELUProjection(dim, inner), nn.Dropout(dropout), nn.Linear(inner, dim)]
        if final_dropout:
            layers.append(nn.Dropout(dropout))
        self.net = nn.ModuleList(layers)

    def forward(self, x: Tensor) -> Tensor:
        for layer in self.net:
            x = layer(x)
        return x


class BasicTransformerBlock(nn.Module):
    """Pre-norm block: x + attn1(norm1(x)[, context]) then x + ff(norm3(x)).

    ``ada_norm``: norm1 is an :class:`AdaLayerNorm` on the timestep embedding and norm3 has no affine (the DiT);
    otherwise both are affine LayerNorms (the VL self-attention). ``context_dim`` makes attn1 a cross-attention."""

    def __init__(self, dim: int, heads: int, head_dim: int, *, context_dim: int | None = None,
                 ada_norm: bool = False, dropout: float = 0.0, final_dropout: bool = True,
                 norm_eps: float = 1e-5) -> None:
        super().__init__()
        self.ada_norm = ada_norm
        self.norm1 = AdaLayerNorm(dim, eps=norm_eps) if ada_norm else nn.LayerNorm(dim, eps=norm_eps)
        self.attn1 = Attention(dim, heads, head_dim, context_dim=context_dim, dropout=dropout)
        self.norm3 = nn.LayerNorm(dim, eps=norm_eps, elementwise_affine=not ada_norm)
        self.ff = FeedForward(dim, dropout=dropout, final_dropout=final_dropout)
        self.final_dropout = nn.Dropout(dropout) if final_dropout else None

    @property
    def is_cross(self) -> bool:
        return self.attn1.is_cross

    def forward(self, x: Tensor, temb: Tensor | None = None, context: Tensor | None = None,
                context_mask: Tensor | None = None, self_mask: Tensor | None = None) -> Tensor:
        h = self.norm1(x, temb) if self.ada_norm else self.norm1(x)
        if self.is_cross:
            if context is None:
                raise ValueError("a cross-attention block needs a context")
            a = self.attn1(h, context, context_mask)
        else:
            a = self.attn1(h, None, self_mask)
        if self.final_dropout is not None:
            a = self.final_dropout(a)
        x = x + a
        return x + self.ff(self.norm3(x))


class DiT(nn.Module):
    """The denoiser (``action_head.model``): timestep encoder, ``num_layers`` AdaLN blocks of width
    heads x head_dim, cross-attention to the context on even blocks and self-attention on odd ones, then
    ``norm_out`` (no affine) modulated by ``proj_out_1`` (shift, scale) and ``proj_out_2`` to ``output_dim``."""

    def __init__(self, *, num_layers: int, heads: int, head_dim: int, context_dim: int, output_dim: int,
                 dropout: float = 0.0, final_dropout: bool = True) -> None:
        super().__init__()
        inner = heads * head_dim
        self.inner_dim = inner
        self.timestep_encoder = TimestepEncoder(inner)
        self.transformer_blocks = nn.ModuleList([
            BasicTransformerBlock(inner, heads, head_dim, context_dim=context_dim if i % 2 == 0 else None,
                                  ada_norm=True, dropout=dropout, final_dropout=final_dropout)
            for i in range(num_layers)
        ])
        self.norm_out = nn.LayerNorm(inner, eps=1e-6, elementwise_affine=False)
        self.proj_out_1 = nn.Linear(inner, 2 * inner)
        self.proj_out_2 = nn.Linear(inner, output_dim)

    def forward(self, x: Tensor, context: Tensor, timestep: Tensor, context_mask: Tensor | None = None) -> Tensor:
        """x (B, T, inner); context (B, S, context_dim); timestep (B,) int64 buckets -> (B, T, output_dim)."""
        temb = self.timestep_encoder(timestep)
        for block in self.transformer_blocks:
            x = block(x, temb, context=context, context_mask=context_mask)
        shift, scale = self.proj_out_1(F.silu(temb)).chunk(2, dim=-1)
        x = self.norm_out(x) * (1 + scale[:, None]) + shift[:, None]
        return self.proj_out_2(x)


class SelfAttentionTransformer(nn.Module):
    """``vl_self_attention``: plain pre-norm self-attention blocks over the context (affine LayerNorms)."""

    def __init__(self, *, num_layers: int, heads: int, head_dim: int, dropout: float = 0.0,
                 final_dropout: bool = True) -> None:
        super().__init__()
        self.transformer_blocks = nn.ModuleList([
            BasicTransformerBlock(heads * head_dim, heads, head_dim, dropout=dropout, final_dropout=final_dropout)
            for _ in range(num_layers)
        ])

    def forward(self, x: Tensor, mask: Tensor | None = None) -> Tensor:
        for block in self.transformer_blocks:
            x = block(x, self_mask=mask)
        return x


class CategorySpecificLinear(nn.Module):
    """A linear layer per category: ``W`` (C, in, out), ``b`` (C, out); x (B, T, in), ids (B,) -> (B, T, out).

    ``init_std``: W ~ N(0, init_std²); GR00T's constant 0.02, or None for 1/sqrt(in_dim) (fan-in)."""

    def __init__(self, num_categories: int, in_dim: int, out_dim: int, init_std: float | None = 0.02) -> None:
        super().__init__()
        self.num_categories = num_categories
        std = in_dim ** -0.5 if init_std is None else float(init_std)
        self.W = nn.Parameter(std * torch.randn(num_categories, in_dim, out_dim))
        self.b = nn.Parameter(torch.zeros(num_categories, out_dim))

    def forward(self, x: Tensor, ids: Tensor) -> Tensor:
        return torch.bmm(x, self.W[ids]) + self.b[ids][:, None]


class CategorySpecificMLP(nn.Module):
    """``layer1`` -> ReLU -> ``layer2``, per category."""

    def __init__(self, num_categories: int, in_dim: int, hidden_dim: int, out_dim: int,
                 init_std: float | None = 0.02) -> None:
        super().__init__()
        self.layer1 = CategorySpecificLinear(num_categories, in_dim, hidden_dim, init_std)
        self.layer2 = CategorySpecificLinear(num_categories, hidden_dim, out_dim, init_std)

    def forward(self, x: Tensor, ids: Tensor) -> Tensor:
        return self.layer2(F.relu(self.layer1(x, ids)), ids)


class MultiEmbodimentActionEncoder(nn.Module):
    """(B, H, A) noisy actions, (B,) buckets -> (B, H, W): W3(swish(W2([W1 a, sin-cos(bucket)]))), per category."""

    def __init__(self, action_dim: int, width: int, num_categories: int, init_std: float | None = 0.02) -> None:
        super().__init__()
        self.width = width
        self.W1 = CategorySpecificLinear(num_categories, action_dim, width, init_std)
        self.W2 = CategorySpecificLinear(num_categories, 2 * width, width, init_std)
        self.W3 = CategorySpecificLinear(num_categories, width, width, init_std)

    def forward(self, actions: Tensor, timesteps: Tensor, ids: Tensor) -> Tensor:
        B, H, _ = actions.shape
        if timesteps.shape != (B,):
            raise ValueError(f"timesteps must be ({B},), got {tuple(timesteps.shape)}")
        a = self.W1(actions, ids)
        tau = sinusoidal_encoding(timesteps[:, None].expand(B, H), self.width).to(a.dtype)
        x = self.W2(torch.cat([a, tau], dim=-1), ids)
        return self.W3(x * torch.sigmoid(x), ids)


# ---------------------------------------------------------------------------------------------------- flow matching
def flow_matching_pair(action: Tensor, noise: Tensor, t: Tensor) -> tuple[Tensor, Tensor]:
    """-> (x_t = (1 - t) ε + t a, velocity target a - ε); t (B,) broadcast over (B, H, A)."""
    tt = t.to(action.dtype)[:, None, None]
    return (1 - tt) * noise + tt * action, action - noise


def masked_mse(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """Mean of (pred - target)^2 over the True entries of ``mask`` (same shape); 0 (still a graph node of ``pred``)
    when no entry is valid, never NaN."""
    if mask.shape != pred.shape or target.shape != pred.shape:
        raise ValueError(f"pred {tuple(pred.shape)}, target {tuple(target.shape)} and mask {tuple(mask.shape)} "
                         "must have one shape")
    m = mask.to(pred.dtype)
    sq = (pred.float() - target.float()).pow(2) * m
    return sq.sum() / m.sum().clamp_min(1.0)


def euler_integrate(velocity: Callable[[Tensor, float], Tensor], x0: Tensor, num_steps: int) -> Tensor:
    """x_{k+1} = x_k + v(x_k, t_k) / num_steps from t_0 = 0, t_k = k / num_steps (k < num_steps): x at t = 1."""
    if num_steps < 1:
        raise ValueError(f"num_steps must be >= 1, got {num_steps}")
    x, dt = x0, 1.0 / num_steps
    for k in range(num_steps):
        x = x + dt * velocity(x, k / num_steps)
    return x


def check_noise_scale(scale: float, name: str = "inference_noise_scale") -> float:
    """``scale`` as a float, or a ValueError unless it is finite and >= 0 (x_0 = scale · ε at inference)."""
    if not (math.isfinite(float(scale)) and float(scale) >= 0):
        raise ValueError(f"{name} must be a finite number >= 0, got {scale}")
    return float(scale)


def head_sampling(head_cfg: Any) -> dict[str, Any]:
    """How a head of config ``head_cfg`` (a mapping of :class:`FlowMatchingActionHead`'s arguments; missing keys
    take the constructor's defaults) samples: {noise_scale, num_steps}."""
    head = head_cfg or {}
    return {"noise_scale": float(head.get("inference_noise_scale", 1.0)),
            "num_steps": int(head.get("num_inference_timesteps", 4))}


class FlowMatchingActionHead(nn.Module):
    """GR00T-N1.5-style flow-matching action head (module docstring). Sizes of the released model in brackets.

    Args:
        backbone_embedding_dim: context width C [2048, the LM hidden size; the stage-2 module fills it in].
        action_dim [128], action_horizon [16], max_state_dim [128]: padded sizes.
        hidden_size: the decoder's width and the DiT output [1024]; also the state encoder's hidden width.
        input_embedding_dim: W, the DiT width [1536]; must equal ``num_heads * head_dim``.
        num_layers, num_heads, head_dim: the DiT [16, 32, 48].
        vl_layers, vl_heads, vl_head_dim: ``vl_self_attention`` [4, 32, 64]; vl_heads * vl_head_dim must be C.
        max_num_embodiments: slots of the per-embodiment MLPs [32].
        max_seq_len: rows of ``position_embedding`` [1024]; num_target_vision_tokens: rows of ``future_tokens`` [0].
        dropout, vl_dropout, final_dropout: *reading* (GR00T N1.5's config: 0.2, 0.2, True).
        noise_beta_alpha, noise_beta_beta, noise_s: t = (s - Beta(α, β)) / s [1.5, 1.0, 0.999].
        num_timestep_buckets: bucket = ⌊buckets · t⌋ [1000]; num_inference_timesteps: Euler steps [4].
        inference_noise_scale: x_0 = scale · ε at inference [1: the released code's draw]; a *reading* below 1
            (0 integrates from x_0 = 0: one chunk per observation, near the centre of the learned distribution).
        mask_context: *reading*: exclude context padding from attention (GR00T attends to it).
        category_init_std: the per-embodiment layers' initial weight std [GR00T's 0.02]; None: 1/sqrt(fan-in).
            0.02 suits the released widths (1/sqrt(1024..3072) = 0.018..0.031); at the tiny head's 64..128 it is
            4-8x below fan-in scaling and the head barely trains (tests/models/vla/test_vla_action_head.py).
    """

    def __init__(self, *, backbone_embedding_dim: int, action_dim: int = 128, action_horizon: int = 16,
                 max_state_dim: int = 128, hidden_size: int = 1024, input_embedding_dim: int = 1536,
                 num_layers: int = 16, num_heads: int = 32, head_dim: int = 48, vl_layers: int = 4,
                 vl_heads: int = 32, vl_head_dim: int = 64, max_num_embodiments: int = 32,
                 max_seq_len: int = 1024, num_target_vision_tokens: int = 0, dropout: float = 0.2,
                 vl_dropout: float = 0.2, final_dropout: bool = True, noise_beta_alpha: float = 1.5,
                 noise_beta_beta: float = 1.0, noise_s: float = 0.999, num_timestep_buckets: int = 1000,
                 num_inference_timesteps: int = 4, mask_context: bool = True,
                 category_init_std: float | None = 0.02, inference_noise_scale: float = 1.0) -> None:
        super().__init__()
        inference_noise_scale = check_noise_scale(inference_noise_scale)
        if num_heads * head_dim != input_embedding_dim:
            raise ValueError(f"the DiT width num_heads * head_dim = {num_heads} * {head_dim} must equal "
                             f"input_embedding_dim = {input_embedding_dim}")
        if vl_layers and vl_heads * vl_head_dim != backbone_embedding_dim:
            raise ValueError(f"vl_self_attention's width vl_heads * vl_head_dim = {vl_heads} * {vl_head_dim} must "
                             f"equal the context width backbone_embedding_dim = {backbone_embedding_dim}")
        if action_horizon + 1 + num_target_vision_tokens > max_seq_len:
            raise ValueError(f"action_horizon {action_horizon} exceeds position_embedding rows {max_seq_len}")
        self.config: dict[str, Any] = {k: v for k, v in locals().items() if k not in ("self", "__class__")}
        self.action_dim, self.action_horizon, self.max_state_dim = action_dim, action_horizon, max_state_dim
        self.num_embodiments = max_num_embodiments
        self.noise_beta_alpha, self.noise_beta_beta, self.noise_s = noise_beta_alpha, noise_beta_beta, noise_s
        self.num_timestep_buckets = num_timestep_buckets
        self.num_inference_timesteps = num_inference_timesteps
        self.inference_noise_scale = inference_noise_scale
        self.mask_context = mask_context

        self.model = DiT(num_layers=num_layers, heads=num_heads, head_dim=head_dim,
                         context_dim=backbone_embedding_dim, output_dim=hidden_size, dropout=dropout,
                         final_dropout=final_dropout)
        std = category_init_std
        self.state_encoder = CategorySpecificMLP(max_num_embodiments, max_state_dim, hidden_size, input_embedding_dim,
                                                 std)
        self.action_encoder = MultiEmbodimentActionEncoder(action_dim, input_embedding_dim, max_num_embodiments, std)
        self.action_decoder = CategorySpecificMLP(max_num_embodiments, hidden_size, hidden_size, action_dim, std)
        self.future_tokens = nn.Embedding(num_target_vision_tokens, input_embedding_dim)
        self.vlln = nn.LayerNorm(backbone_embedding_dim)
        self.vl_self_attention = SelfAttentionTransformer(num_layers=vl_layers, heads=vl_heads, head_dim=vl_head_dim,
                                                          dropout=vl_dropout, final_dropout=final_dropout)
        self.position_embedding = nn.Embedding(max_seq_len, input_embedding_dim)
        nn.init.normal_(self.future_tokens.weight, std=0.02)
        nn.init.normal_(self.position_embedding.weight, std=0.02)

    # ------------------------------------------------------------------ pieces
    def sample_time(self, batch_size: int, device: torch.device | str | None = None) -> Tensor:
        """(B,) float32 t = (s - u) / s, u ~ Beta(α, β) from the global RNG (seeded by the run)."""
        beta = torch.distributions.Beta(torch.tensor(self.noise_beta_alpha, device=device),
                                        torch.tensor(self.noise_beta_beta, device=device))
        return (self.noise_s - beta.sample((batch_size,))) / self.noise_s

    def bucket(self, t: Tensor) -> Tensor:
        """(B,) t -> int64 ⌊buckets · t⌋ (truncation: t in (-0.001, 0), the Beta's far tail, maps to 0)."""
        return (t * self.num_timestep_buckets).long()

    def _check_inputs(self, context: Tensor, state: Tensor, embodiment_id: Tensor, context_mask: Tensor | None):
        B = context.shape[0]
        if context.ndim != 3 or context.shape[2] != self.vlln.normalized_shape[0]:
            raise ValueError(f"context must be (B, S, {self.vlln.normalized_shape[0]}), got {tuple(context.shape)}")
        if state.shape != (B, self.max_state_dim):
            raise ValueError(f"state must be ({B}, {self.max_state_dim}), got {tuple(state.shape)}")
        if embodiment_id.shape != (B,) or embodiment_id.dtype != torch.long:
            raise ValueError(f"embodiment_id must be ({B},) int64, got {embodiment_id.dtype} "
                             f"{tuple(embodiment_id.shape)}")
        if B and (int(embodiment_id.min()) < 0 or int(embodiment_id.max()) >= self.num_embodiments):
            raise ValueError(f"embodiment_id must lie in [0, {self.num_embodiments}), got "
                             f"{sorted(set(embodiment_id.tolist()))}")
        if context_mask is not None and (context_mask.shape != context.shape[:2] or context_mask.dtype != torch.bool):
            raise ValueError(f"context_mask must be {tuple(context.shape[:2])} bool, got {context_mask.dtype} "
                             f"{tuple(context_mask.shape)}")
        if context_mask is not None and B and not bool(context_mask.any(dim=1).all()):
            raise ValueError("every sample needs at least one valid context position (context_mask)")

    def encode_context(self, context: Tensor, context_mask: Tensor | None) -> tuple[Tensor, Tensor | None]:
        """vlln then vl_self_attention; -> (context, the key mask the DiT uses or None)."""
        mask = context_mask if self.mask_context else None
        return self.vl_self_attention(self.vlln(context), mask), mask

    def velocity(self, context: Tensor, context_mask: Tensor | None, state_features: Tensor, x_t: Tensor,
                 bucket: Tensor, embodiment_id: Tensor) -> Tensor:
        """Predicted velocity (B, H, A) of noisy actions x_t (B, H, A) at timestep buckets (B,), for an encoded
        context (:meth:`encode_context`) and state token (B, 1, W)."""
        a = self.action_encoder(x_t, bucket, embodiment_id)
        a = a + self.position_embedding.weight[: a.shape[1]][None]
        future = self.future_tokens.weight[None].expand(a.shape[0], -1, -1)
        out = self.model(torch.cat([state_features, future, a], dim=1), context, bucket, context_mask)
        return self.action_decoder(out, embodiment_id)[:, -x_t.shape[1]:]

    def encode_state(self, state: Tensor, embodiment_id: Tensor) -> Tensor:
        return self.state_encoder(state[:, None], embodiment_id)

    # ------------------------------------------------------------------ training and inference
    def forward(self, context: Tensor, state: Tensor, action: Tensor, action_mask: Tensor, embodiment_id: Tensor,
                context_mask: Tensor | None = None, noise: Tensor | None = None,
                t: Tensor | None = None) -> dict[str, Tensor]:
        """Flow-matching loss. context (B, S, C) [+ context_mask (B, S) bool]; state (B, max_state_dim);
        action, action_mask (B, H, A) (float, bool); embodiment_id (B,) int64; ``noise`` / ``t`` fixed for tests.

        -> ``loss`` (masked MSE, 0 with no valid entry), ``pred`` and ``target`` velocities (B, H, A), ``t`` (B,)."""
        self._check_inputs(context, state, embodiment_id, context_mask)
        B = context.shape[0]
        if action.shape != (B, self.action_horizon, self.action_dim):
            raise ValueError(f"action must be ({B}, {self.action_horizon}, {self.action_dim}), got "
                             f"{tuple(action.shape)}")
        if action_mask.shape != action.shape or action_mask.dtype != torch.bool:
            raise ValueError(f"action_mask must be {tuple(action.shape)} bool, got {action_mask.dtype} "
                             f"{tuple(action_mask.shape)}")
        action = torch.where(action_mask, action, torch.zeros_like(action))  # padded entries never leak NaN
        noise = torch.randn_like(action) if noise is None else noise
        t = self.sample_time(B, action.device) if t is None else t
        x_t, target = flow_matching_pair(action, noise, t)
        ctx, cmask = self.encode_context(context, context_mask)
        pred = self.velocity(ctx, cmask, self.encode_state(state, embodiment_id), x_t, self.bucket(t), embodiment_id)
        return {"loss": masked_mse(pred, target, action_mask), "pred": pred, "target": target, "t": t}

    @torch.no_grad()
    def get_action(self, context: Tensor, state: Tensor, embodiment_id: Tensor, context_mask: Tensor | None = None,
                   noise: Tensor | None = None, generator: torch.Generator | None = None,
                   num_steps: int | None = None) -> Tensor:
        """Actions (B, H, A): Euler integration of the predicted velocity from ``noise`` (used as given; default:
        ``inference_noise_scale`` times a draw from ``generator``) over ``num_steps`` (default
        ``num_inference_timesteps``) steps."""
        self._check_inputs(context, state, embodiment_id, context_mask)
        B = context.shape[0]
        shape = (B, self.action_horizon, self.action_dim)
        if noise is None:
            noise = self.inference_noise_scale * torch.randn(shape, generator=generator, device=context.device,
                                                             dtype=context.dtype)  # x 1.0 is exact
        elif noise.shape != shape:
            raise ValueError(f"noise must be {shape}, got {tuple(noise.shape)}")
        ctx, cmask = self.encode_context(context, context_mask)
        sf = self.encode_state(state, embodiment_id)

        def v(x: Tensor, t: float) -> Tensor:
            bucket = torch.full((B,), int(t * self.num_timestep_buckets), dtype=torch.long, device=x.device)
            return self.velocity(ctx, cmask, sf, x, bucket, embodiment_id)

        return euler_integrate(v, noise, num_steps or self.num_inference_timesteps)
