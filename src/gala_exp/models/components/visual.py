"""Visual encoders: images -> patch tokens.

Both encoders take ``images: (B, 3, H, W)`` uint8 (0..255) or float (0..1), apply ImageNet normalisation, and return
``(B, P, out_dim)`` patch tokens in row-major patch order with positional information already mixed in. ``out_dim``
and ``frozen`` are attributes the latent action model reads.

- :class:`ConvSmall`: a small trainable CNN, the CPU default (``P = ceil(H/s) * ceil(W/s)``, ``s = 2 ** stages``).
- :class:`DINOv2`: the DINOv2 ViT (patch 14, class token, optional register tokens, LayerScale, MLP or SwiGLU,
  bicubic positional-embedding interpolation), written here with the official checkpoints' state-dict keys
  (``patch_embed.proj.weight``, ``blocks.0.attn.qkv.weight``, ``blocks.0.ls1.gamma``, ``norm.weight``, ``pos_embed``,
  ``cls_token``, ``register_tokens``, ``mask_token``) so a local ``dinov2_vits14_pretrain.pth`` loads strictly. It is
  frozen (the paper's setting) and never downloads anything.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gala_exp.models.components.transformer import Block

__all__ = ["CONV_SMALL_CHANNELS", "IMAGENET_MEAN", "IMAGENET_STD", "ConvSmall", "DINOv2", "imagenet_normalize",
           "sincos_2d"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: ConvSmall's default stage widths: 4 stride-2 stages, patch stride 16.
CONV_SMALL_CHANNELS: tuple[int, ...] = (32, 64, 128, 128)


def imagenet_normalize(images: Tensor) -> Tensor:
    """(B, 3, H, W) uint8 in 0..255 or float in 0..1 -> float32 ``(x - mean) / std`` with ImageNet statistics."""
    if images.ndim != 4 or images.shape[1] != 3:
        raise ValueError(f"images must be (B, 3, H, W), got {tuple(images.shape)}")
    x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
    mean = torch.tensor(IMAGENET_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def sincos_2d(h: int, w: int, dim: int, *, device=None, dtype=torch.float32) -> Tensor:
    """Fixed 2D sine-cosine positional embedding (h * w, dim), row-major; half the channels encode y, half x."""
    if dim % 4:
        raise ValueError(f"sincos_2d needs dim divisible by 4, got {dim}")
    quarter = dim // 4
    freq = 1.0 / (10000.0 ** (torch.arange(quarter, device=device, dtype=torch.float32) / quarter))
    ys, xs = torch.meshgrid(
        torch.arange(h, device=device, dtype=torch.float32), torch.arange(w, device=device, dtype=torch.float32),
        indexing="ij",
    )
    ay, ax = ys.reshape(-1, 1) * freq, xs.reshape(-1, 1) * freq
    return torch.cat([ay.sin(), ay.cos(), ax.sin(), ax.cos()], dim=1).to(dtype)


def _freeze(module: nn.Module) -> None:
    module.requires_grad_(False)
    module.eval()


def _load_local_state_dict(module: nn.Module, weights: str | Path, what: str, hint: str) -> None:
    path = Path(weights).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"{what} weights not found at {path}. {hint} Nothing is downloaded.")
    state = torch.load(path, map_location="cpu", weights_only=True)
    if not isinstance(state, dict):
        raise TypeError(f"{path} does not hold a state dict (got {type(state).__name__})")
    try:
        module.load_state_dict(state, strict=True)
    except RuntimeError as err:
        raise RuntimeError(f"{path} does not match this {what} configuration: {err}") from err


class ConvSmall(nn.Module):
    """Small trainable CNN: ``stages`` stride-2 3x3 convolutions (GroupNorm, GELU), a 1x1 projection, and a fixed 2D
    sine-cosine positional embedding added to the output tokens.

    GroupNorm, not BatchNorm: statistics stay per sample, so masked (zero) view slots cannot leak into valid ones.

    Args:
        out_dim: token dimension.
        channels: output channels of each stride-2 stage (``len(channels)`` stages, stride ``2 ** len``); None =
            :data:`CONV_SMALL_CHANNELS` (what a config without a choice gets).
        weights: optional local state-dict path of this same encoder (strict).
        frozen: freeze the parameters (e.g. a pretrained ConvSmall reused downstream).

    ``forward(images (B, 3, H, W)) -> (B, ceil(H/s) * ceil(W/s), out_dim)``.
    """

    def __init__(
        self,
        out_dim: int = 128,
        channels: tuple[int, ...] | list[int] | None = CONV_SMALL_CHANNELS,
        *,
        weights: str | None = None,
        frozen: bool = False,
    ) -> None:
        super().__init__()
        if out_dim % 4:
            raise ValueError(f"out_dim must be divisible by 4 (sine-cosine positions), got {out_dim}")
        channels = CONV_SMALL_CHANNELS if channels is None else tuple(int(c) for c in channels)
        if not channels or min(channels) < 1:
            raise ValueError(f"channels must be a non-empty list of positive widths, got {list(channels)}")
        layers: list[nn.Module] = []
        c_in = 3
        for c in channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.GroupNorm(math.gcd(8, c), c), nn.GELU()]
            c_in = c
        self.stages = nn.Sequential(*layers)
        self.proj = nn.Conv2d(c_in, out_dim, 1)
        self.out_dim = out_dim
        self.stride = 2 ** len(channels)
        self.frozen = frozen
        if weights is not None:
            _load_local_state_dict(self, weights, "ConvSmall", "Point `weights` at a saved ConvSmall state dict.")
        if frozen:
            _freeze(self)

    def train(self, mode: bool = True) -> ConvSmall:
        return super().train(mode and not self.frozen)

    def forward(self, images: Tensor) -> Tensor:
        x = self.proj(self.stages(imagenet_normalize(images)))  # (B, D, h, w)
        _, D, h, w = x.shape
        tokens = x.flatten(2).transpose(1, 2)
        return tokens + sincos_2d(h, w, D, device=x.device, dtype=tokens.dtype)


# name -> (embed_dim, depth, num_heads, ffn, num_register_tokens, interpolate_antialias, interpolate_offset), as the
# official hub entries build them: the v1 checkpoints interpolate with the +0.1 offset, the *_reg ones with antialias.
_DINOV2_ARCHS: dict[str, tuple[int, int, int, str, int, bool, float]] = {
    "vits14": (384, 12, 6, "mlp", 0, False, 0.1),
    "vitb14": (768, 12, 12, "mlp", 0, False, 0.1),
    "vitl14": (1024, 24, 16, "mlp", 0, False, 0.1),
    "vitg14": (1536, 40, 24, "swiglu", 0, False, 0.1),
    "vits14_reg": (384, 12, 6, "mlp", 4, True, 0.0),
    "vitb14_reg": (768, 12, 12, "mlp", 4, True, 0.0),
    "vitl14_reg": (1024, 24, 16, "mlp", 4, True, 0.0),
    "vitg14_reg": (1536, 40, 24, "swiglu", 4, True, 0.0),
}


class _PatchEmbed(nn.Module):
    def __init__(self, patch_size: int, dim: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size)

    def forward(self, x: Tensor) -> Tensor:
        return self.proj(x).flatten(2).transpose(1, 2)  # (B, h * w, D)


class DINOv2(nn.Module):
    """DINOv2 ViT, frozen, from a local checkpoint. ``forward(images (B, 3, H, W)) -> (B, (H/14) * (W/14), D)``:
    the final-norm patch tokens (DINOv2's ``x_norm_patchtokens``). H and W must be multiples of the patch size.

    Args:
        arch: one of ``vits14, vitb14, vitl14, vitg14`` and their ``*_reg`` (4 register tokens) variants; the
            explicit size arguments below override it (tests build tiny random-init models this way).
        weights: local path of the official checkpoint (e.g. ``dinov2_vits14_pretrain.pth``), loaded strictly.
        random_init: allow ``weights=None`` (random weights), for tests only.
        frozen: freeze the parameters and keep eval mode (the paper's setting; default).
        embed_dim, depth, num_heads, ffn, num_register_tokens: architecture overrides.
        img_size: the pretraining resolution that sizes ``pos_embed`` (518 for the official checkpoints: 37 x 37).
        layerscale_init: LayerScale initial value (only matters for random init).
        interpolate_offset, interpolate_antialias: positional-embedding interpolation as the official model does it
            (``offset > 0``: scale factor ``(n + offset) / M``; otherwise an explicit output size).
    """

    def __init__(
        self,
        arch: str = "vits14",
        weights: str | None = None,
        *,
        random_init: bool = False,
        frozen: bool = True,
        embed_dim: int | None = None,
        depth: int | None = None,
        num_heads: int | None = None,
        ffn: str | None = None,
        num_register_tokens: int | None = None,
        mlp_ratio: float = 4.0,
        patch_size: int = 14,
        img_size: int = 518,
        layerscale_init: float = 1.0,
        interpolate_offset: float | None = None,
        interpolate_antialias: bool | None = None,
    ) -> None:
        super().__init__()
        if arch not in _DINOV2_ARCHS:
            raise ValueError(f"unknown DINOv2 arch {arch!r}; choose one of {sorted(_DINOV2_ARCHS)}")
        d, n_layers, heads, ffn_kind, n_reg, antialias, offset = _DINOV2_ARCHS[arch]
        self.embed_dim = embed_dim if embed_dim is not None else d
        depth = depth if depth is not None else n_layers
        num_heads = num_heads if num_heads is not None else heads
        ffn = ffn if ffn is not None else ffn_kind
        self.num_register_tokens = num_register_tokens if num_register_tokens is not None else n_reg
        self.interpolate_antialias = interpolate_antialias if interpolate_antialias is not None else antialias
        self.interpolate_offset = interpolate_offset if interpolate_offset is not None else offset
        self.patch_size = patch_size
        self.out_dim = self.embed_dim
        self.frozen = frozen

        grid = img_size // patch_size
        self.patch_embed = _PatchEmbed(patch_size, self.embed_dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, self.embed_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, grid * grid + 1, self.embed_dim))
        if self.num_register_tokens:
            self.register_tokens = nn.Parameter(torch.zeros(1, self.num_register_tokens, self.embed_dim))
        self.blocks = nn.ModuleList(
            Block(self.embed_dim, num_heads, mlp_ratio=mlp_ratio, ffn=ffn, layerscale_init=layerscale_init, eps=1e-6)
            for _ in range(depth)
        )
        self.norm = nn.LayerNorm(self.embed_dim, eps=1e-6)
        self.mask_token = nn.Parameter(torch.zeros(1, self.embed_dim))  # unused here; kept for strict loading

        if weights is None:
            if not random_init:
                raise ValueError(
                    "DINOv2 needs `weights`: the local path of the official checkpoint (e.g. "
                    f"dinov2_{arch}_pretrain.pth). `weights: null` is only allowed with `random_init: true` (tests)."
                )
            self._init_random()
        else:
            if random_init:
                raise ValueError("give either `weights` or `random_init: true`, not both")
            name = f"dinov2_{arch.replace('_reg', '')}"
            fname = f"{name}_reg4_pretrain.pth" if arch.endswith("_reg") else f"{name}_pretrain.pth"
            _load_local_state_dict(
                self, weights, f"DINOv2 {arch}",
                f"Download {fname} (https://dl.fbaipublicfiles.com/dinov2/{name}/{fname}) on a machine with internet "
                f"access, put it at that path, or set `model.visual_encoder.weights` to where it is.",
            )
        if frozen:
            _freeze(self)

    def _init_random(self) -> None:
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.normal_(self.cls_token, std=1e-6)
        if self.num_register_tokens:
            nn.init.normal_(self.register_tokens, std=1e-6)
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.trunc_normal_(m.weight, std=0.02)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)

    def train(self, mode: bool = True) -> DINOv2:
        return super().train(mode and not self.frozen)

    def interpolate_pos_encoding(self, h: int, w: int, dtype: torch.dtype) -> Tensor:
        """(1, 1 + h * w, D) positional embedding for an h x w patch grid (class token first)."""
        n = self.pos_embed.shape[1] - 1
        if n == h * w and h == w:
            return self.pos_embed.to(dtype)
        pos = self.pos_embed.float()
        cls_pos, patch_pos = pos[:, :1], pos[:, 1:]
        m = int(math.sqrt(n))
        if m * m != n:
            raise ValueError(f"pos_embed holds {n} patch positions, not a square grid")
        grid = patch_pos.reshape(1, m, m, -1).permute(0, 3, 1, 2)
        if self.interpolate_offset:
            # The offset (DINO's historical fix for float rounding) changes the sampling grid slightly; the
            # official checkpoints were evaluated with it, so keep it.
            kwargs = {"scale_factor": ((h + self.interpolate_offset) / m, (w + self.interpolate_offset) / m)}
        else:
            kwargs = {"size": (h, w)}
        grid = F.interpolate(grid, mode="bicubic", antialias=self.interpolate_antialias, **kwargs)
        if grid.shape[-2:] != (h, w):
            raise RuntimeError(f"positional interpolation gave {tuple(grid.shape[-2:])}, expected {(h, w)}")
        patch_pos = grid.permute(0, 2, 3, 1).reshape(1, h * w, -1)
        return torch.cat([cls_pos, patch_pos], dim=1).to(dtype)

    def forward_features(self, x: Tensor) -> dict[str, Tensor]:
        """Normalised images (B, 3, H, W) -> ``cls`` (B, D), ``registers`` (B, R, D), ``patch`` (B, P, D), all after
        the final norm."""
        B, _, H, W = x.shape
        p = self.patch_size
        if H % p or W % p:
            raise ValueError(f"DINOv2 needs H and W divisible by the patch size {p}, got {H} x {W}")
        tokens = self.patch_embed(x)
        tokens = torch.cat([self.cls_token.expand(B, -1, -1).to(tokens.dtype), tokens], dim=1)
        tokens = tokens + self.interpolate_pos_encoding(H // p, W // p, tokens.dtype)
        if self.num_register_tokens:
            # Registers carry no position: inserted after the class token once positions are added.
            reg = self.register_tokens.expand(B, -1, -1).to(tokens.dtype)
            tokens = torch.cat([tokens[:, :1], reg, tokens[:, 1:]], dim=1)
        for block in self.blocks:
            tokens = block(tokens)
        tokens = self.norm(tokens)
        r = 1 + self.num_register_tokens
        return {"cls": tokens[:, 0], "registers": tokens[:, 1:r], "patch": tokens[:, r:]}

    def forward(self, images: Tensor) -> Tensor:
        x = imagenet_normalize(images)
        if self.frozen:
            with torch.no_grad():
                return self.forward_features(x)["patch"]
        return self.forward_features(x)["patch"]
