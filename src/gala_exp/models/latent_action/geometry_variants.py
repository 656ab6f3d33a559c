"""Geometry variants of the stage-1 latent action model: GALA and its ablations as config swaps (DESIGN §7).

A variant turns the geometric inputs of a batch into per-frame, per-hand tokens for the spatio-temporal
transformer, decodes the other frame from one frame plus the geometric latent, and measures the error. The module
runs it on the forward pair (start -> goal) and on the time-reversed pair (goal -> start) with the same weights.

============================  =====================================================================  ===========
variant (``name``)            geometric stream                                                       error
============================  =====================================================================  ===========
``points_shared`` (GALA)      one bimanual latent (4 x 128) from both hands' clouds                  Chamfer
``none`` (GALA w/o PC)        none: the visual latent only                                           -
``hand_motion`` (METIS)       per-hand latents (4 x 128 each) from keypoint motion                   keypoint MSE
``native`` (Native Kin.)      per-hand latents (4 x 128 each) from native joint vectors + embodiment joint MSE
``opfa`` (OPFA)               no transition: per-frame, per-hand cloud VQ autoencoder, 8 x 128 codes Chamfer
============================  =====================================================================  ===========

The two hands of a per-hand variant share one codebook (K = 8), like GALA's single geometric codebook.
Tensor layout throughout: ``(M, 2, H, ...)`` = (sample, frame start|goal, hand left|right, ...), H = 2.

*Readings* (configurable where it matters): a shared latent is decoded once per hand with a hand embedding; METIS'
motion is the keypoint sequence of the pair in the canonical frame (DESIGN §3); Native Kinematics tokenises each
frame's padded joint vector with an embodiment embedding; OPFA flattens its 8 quantised tokens to the 1024-d
embedding of App. B.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, NamedTuple

import torch
from torch import Tensor, nn

from gala_exp.geometry.chamfer import chamfer_distance
from gala_exp.models.components.decoders import FoldingDecoder, PointOffsetDecoder, ResidualMLPDecoder
from gala_exp.models.components.quantizer import QuantizerOutput, VectorQuantizer

__all__ = [
    "GEOMETRY_VARIANTS",
    "HANDS",
    "FrameSet",
    "GeometrySizes",
    "GeometryVariant",
    "HandMotionGeometry",
    "NativeGeometry",
    "NoGeometry",
    "OPFAGeometry",
    "OPFAOutput",
    "PointsSharedGeometry",
    "build_geometry",
    "chamfer_per_hand",
]

HANDS = ("left", "right")


@dataclass(frozen=True)
class GeometrySizes:
    """Sizes a variant is built with; the module fills them from its components and the data config."""

    dim: int  # latent / token dimension D
    num_queries: int  # geometric latent tokens per stream Q
    point_dim: int | None = None  # point-encoder token width
    point_tokens: int | None = None  # point-encoder tokens per cloud T
    num_points: int = 1024  # N
    num_keypoints: int = 21  # K
    native_dim: int = 24  # J
    num_embodiments: int = 1


@dataclass
class FrameSet:
    """Per-frame, per-hand geometric tokens of M samples.

    ``tokens`` (M, 2, H, T, D); ``mask`` (M, 2, H) bool; ``data``: raw inputs the decoder needs, each (M, 2, H, ...);
    ``static``: per-sample tensors without a frame axis, each (M, ...).
    """

    tokens: Tensor
    mask: Tensor
    data: dict[str, Tensor] = field(default_factory=dict)
    static: dict[str, Tensor] = field(default_factory=dict)

    @property
    def pair_mask(self) -> Tensor:
        """(M, H) bool: the hand is valid in both frames, so the transition has a target."""
        return self.mask[:, 0] & self.mask[:, 1]

    def flip(self) -> FrameSet:
        """The time-reversed pair (goal becomes the start)."""
        return replace(self, tokens=self.tokens.flip(1), mask=self.mask.flip(1),
                       data={k: v.flip(1) for k, v in self.data.items()})

    def cat(self, other: FrameSet) -> FrameSet:
        """Concatenate along the sample axis."""
        return FrameSet(
            torch.cat([self.tokens, other.tokens]), torch.cat([self.mask, other.mask]),
            {k: torch.cat([v, other.data[k]]) for k, v in self.data.items()},
            {k: torch.cat([v, other.static[k]]) for k, v in self.static.items()},
        )

    def take(self, index: Tensor | slice) -> FrameSet:
        """Select samples."""
        return FrameSet(self.tokens[index], self.mask[index], {k: v[index] for k, v in self.data.items()},
                        {k: v[index] for k, v in self.static.items()})


def _require(batch: Mapping[str, Any], key: str, ndim: int, dtype: torch.dtype | None = None) -> Tensor:
    if key not in batch:
        raise KeyError(f"batch has no {key!r} (required by this geometry variant; DESIGN §3)")
    x = batch[key]
    if not isinstance(x, Tensor) or x.ndim != ndim:
        raise ValueError(f"batch[{key!r}] must be a {ndim}-d tensor, got {getattr(x, 'shape', type(x))}")
    if dtype is not None and x.dtype != dtype:
        raise ValueError(f"batch[{key!r}] must be {dtype}, got {x.dtype}")
    return x


def _hand_mask(batch: Mapping[str, Any], key: str, B: int) -> Tensor:
    m = _require(batch, key, 3, torch.bool)
    if m.shape != (B, 2, 2):
        raise ValueError(f"batch[{key!r}] must be (B, 2, 2) = ({B}, 2, 2), got {tuple(m.shape)}")
    return m


def _zero_invalid(x: Tensor, mask: Tensor) -> Tensor:
    """Zero entries of invalid (frame, hand) slots, so nothing they hold reaches the model (or its gradient)."""
    m = mask.reshape(*mask.shape, *([1] * (x.ndim - mask.ndim)))
    return torch.where(m, x, torch.zeros((), dtype=x.dtype, device=x.device))


def _masked_mse(pred: Tensor, target: Tensor, mask: Tensor) -> Tensor:
    """(M, H, ...) -> (M, H) mean squared error over the trailing axes, 0 where ``mask`` (M, H) is False."""
    err = (pred.float() - target.float()).pow(2).flatten(2).mean(-1)
    return torch.where(mask, err, torch.zeros_like(err))


def chamfer_per_hand(a: Tensor, b: Tensor, mask: Tensor, chunk_size: int) -> Tensor:
    """(M, H, N, 3) x (M, H, N', 3) -> (M, H) masked Chamfer (float32 regardless of autocast)."""
    M, H = mask.shape
    cd = chamfer_distance(a.flatten(0, 1).float(), b.flatten(0, 1).float(), mask.reshape(-1),
                          chunk_size=chunk_size, reduction="none")
    return cd.reshape(M, H)


class GeometryVariant(nn.Module):
    """Interface of a transition variant (all but OPFA).

    Class attributes: ``name`` (config name), ``metric`` (the error's name in logs: ``chamfer``, ``keypoints``,
    ``native``, or None), ``num_streams`` S, ``hand_stream`` (which stream each hand's tokens belong to),
    ``transition`` (False: per-frame autoencoder), ``uses_point_encoder``, ``plot`` (``points``, ``vector``, None).
    """

    name: ClassVar[str]
    metric: ClassVar[str | None] = None
    num_streams: ClassVar[int] = 0
    hand_stream: ClassVar[tuple[int, ...]] = ()
    transition: ClassVar[bool] = True
    uses_point_encoder: ClassVar[bool] = False
    plot: ClassVar[str | None] = None

    def __init__(self, sizes: GeometrySizes) -> None:
        super().__init__()
        self.sizes = sizes

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        """Tokens of both frames and hands: (M, 2, H, T, D)."""
        raise NotImplementedError(f"geometry {self.name!r} has no frames()")

    def decode(self, frames: FrameSet, latent: Tensor) -> Tensor:
        """Predict frame 1 of every hand from frame 0 and the quantised latent (M, S, Q, D): (M, H, ...)."""
        raise NotImplementedError(f"geometry {self.name!r} has no decode()")

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        """(M, H) error of ``pred`` against frame 1, 0 where the pair is invalid."""
        raise NotImplementedError(f"geometry {self.name!r} has no error()")

    def copy_error(self, frames: FrameSet) -> Tensor:
        """(M, H) error of the copy-the-start baseline (frame 0 as the prediction of frame 1)."""
        raise NotImplementedError(f"geometry {self.name!r} has no copy_error()")

    def target(self, frames: FrameSet) -> Tensor:
        """Frame-1 values the predictions are compared with, (M, H, ...) (for pictures)."""
        raise NotImplementedError(f"geometry {self.name!r} has no target()")

    def source(self, frames: FrameSet) -> Tensor:
        """Frame-0 values, (M, H, ...) (for pictures)."""
        raise NotImplementedError(f"geometry {self.name!r} has no source()")

    def stream_mask(self, frames: FrameSet) -> Tensor:
        """(M, S) bool: the stream has a target in this transition (else its latent is masked out)."""
        pair = frames.pair_mask
        cols = [pair[:, [h for h, s in enumerate(self.hand_stream) if s == k]].any(dim=1)
                for k in range(self.num_streams)]
        return torch.stack(cols, dim=1)


class NoGeometry(GeometryVariant):
    """GALA w/o PC: no geometric stream; the model is its visual branch alone."""

    name = "none"

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        raise RuntimeError("the 'none' geometry variant has no geometric frames")


class PointsSharedGeometry(GeometryVariant):
    """GALA: both hands' clouds -> one shared bimanual latent; the decoder predicts each hand's goal cloud as offsets
    of its start cloud (Chamfer, masked by validity).

    Args:
        sizes: needs ``point_dim``, ``point_tokens``.
        hidden: width of the point decoder.
        chunk_size: Chamfer nearest-neighbour block size.
        decoder_start_tokens, decoder_latent_norm: :class:`PointOffsetDecoder`'s ``use_start_tokens`` /
            ``latent_norm`` (defaults True / False: the decoder as built for the paper recipe).
    """

    name = "points_shared"
    metric = "chamfer"
    num_streams = 1
    hand_stream = (0, 0)
    uses_point_encoder = True
    plot = "points"

    def __init__(self, sizes: GeometrySizes, hidden: int = 128, chunk_size: int = 256,
                 decoder_start_tokens: bool = True, decoder_latent_norm: bool = False) -> None:
        super().__init__(sizes)
        if sizes.point_dim is None or sizes.point_tokens is None:
            raise ValueError(f"geometry {self.name!r} needs a point_encoder (point_dim / point_tokens unset)")
        self.chunk_size = chunk_size
        self.proj = nn.Linear(sizes.point_dim, sizes.dim)
        self.hand_embed = nn.Parameter(torch.empty(2, sizes.dim))
        nn.init.trunc_normal_(self.hand_embed, std=0.02)
        self.decoder = PointOffsetDecoder(sizes.point_dim, sizes.point_tokens, sizes.dim, sizes.num_queries, hidden,
                                          use_start_tokens=decoder_start_tokens, latent_norm=decoder_latent_norm)

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        pts = _require(batch, "points", 5)
        B, _, H, N, C = pts.shape
        if (H, C) != (2, 3) or pts.shape[1] != 2:
            raise ValueError(f"batch['points'] must be (B, 2, 2, N, 3), got {tuple(pts.shape)}")
        mask = _hand_mask(batch, "points_mask", B)
        pts = _zero_invalid(pts.float(), mask)
        enc = point_encoder(pts.reshape(-1, N, 3), mask.reshape(-1))
        enc = enc.reshape(B, 2, 2, *enc.shape[1:])  # (B, 2, H, T, C)
        tokens = self.proj(enc) + self.hand_embed[None, None, :, None]
        return FrameSet(tokens, mask, {"points": pts, "point_tokens": enc})

    def decode(self, frames: FrameSet, latent: Tensor) -> Tensor:
        start, tok = frames.data["points"][:, 0], frames.data["point_tokens"][:, 0]  # (M, H, N, 3), (M, H, T, C)
        M, H = start.shape[:2]
        lat = latent[:, list(self.hand_stream)]  # (M, H, Q, D): the shared latent, once per hand
        hand = torch.arange(H, device=start.device).repeat(M)
        pred = self.decoder(start.flatten(0, 1), tok.flatten(0, 1).to(lat.dtype), lat.flatten(0, 1), hand)
        return pred.reshape(start.shape)

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        return chamfer_per_hand(pred, frames.data["points"][:, 1], frames.pair_mask, self.chunk_size)

    def copy_error(self, frames: FrameSet) -> Tensor:
        pts = frames.data["points"]
        return chamfer_per_hand(pts[:, 0], pts[:, 1], frames.pair_mask, self.chunk_size)

    def source(self, frames: FrameSet) -> Tensor:
        return frames.data["points"][:, 0]

    def target(self, frames: FrameSet) -> Tensor:
        return frames.data["points"][:, 1]


class HandMotionGeometry(GeometryVariant):
    """METIS: per-hand latents from the keypoint motion of the pair (one token per keypoint and frame); the decoder
    regresses the goal keypoints of each hand from its start keypoints and its own latent (MSE).

    Args:
        sizes: needs ``num_keypoints``.
        hidden: decoder width.
    """

    name = "hand_motion"
    metric = "keypoints"
    num_streams = 2
    hand_stream = (0, 1)
    plot = "points"

    def __init__(self, sizes: GeometrySizes, hidden: int = 256) -> None:
        super().__init__(sizes)
        K, D = sizes.num_keypoints, sizes.dim
        self.proj = nn.Linear(3, D)
        self.keypoint_embed = nn.Parameter(torch.empty(K, D))
        self.hand_embed = nn.Parameter(torch.empty(2, D))
        for p in (self.keypoint_embed, self.hand_embed):
            nn.init.trunc_normal_(p, std=0.02)
        self.decoder_hand = nn.Embedding(2, 16)
        self.decoder = ResidualMLPDecoder(K * 3, D, sizes.num_queries, cond_dim=16, hidden=hidden)

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        kp = _require(batch, "keypoints", 5)
        B, _, _, K, _ = kp.shape
        if kp.shape[1:3] != (2, 2) or kp.shape[-1] != 3 or K != self.sizes.num_keypoints:
            raise ValueError(f"batch['keypoints'] must be (B, 2, 2, K={self.sizes.num_keypoints}, 3), "
                             f"got {tuple(kp.shape)}")
        mask = _hand_mask(batch, "keypoints_mask", B)
        kp = _zero_invalid(kp.float(), mask)
        tokens = self.proj(kp) + self.keypoint_embed + self.hand_embed[None, None, :, None]
        return FrameSet(tokens, mask, {"keypoints": kp})

    def decode(self, frames: FrameSet, latent: Tensor) -> Tensor:
        start = frames.data["keypoints"][:, 0]  # (M, H, K, 3)
        M, H = start.shape[:2]
        lat = latent[:, list(self.hand_stream)]
        hand = self.decoder_hand(torch.arange(H, device=start.device)).repeat(M, 1)
        pred = self.decoder(start.flatten(0, 1).flatten(1).to(lat.dtype), lat.flatten(0, 1), hand.to(lat.dtype))
        return pred.reshape(start.shape)

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        return _masked_mse(pred, frames.data["keypoints"][:, 1], frames.pair_mask)

    def copy_error(self, frames: FrameSet) -> Tensor:
        kp = frames.data["keypoints"]
        return _masked_mse(kp[:, 0], kp[:, 1], frames.pair_mask)

    def source(self, frames: FrameSet) -> Tensor:
        return frames.data["keypoints"][:, 0]

    def target(self, frames: FrameSet) -> Tensor:
        return frames.data["keypoints"][:, 1]


class NativeGeometry(GeometryVariant):
    """Native Kinematics: per-hand latents from each frame's padded native joint vector plus an embodiment embedding
    (``tokens_per_frame`` tokens per frame and hand); the decoder regresses the goal joint vector (MSE).

    Args:
        sizes: needs ``native_dim``, ``num_embodiments``.
        hidden: tokeniser and decoder width.
        tokens_per_frame: tokens per (frame, hand).
        embodiment_dim: width of the embodiment embedding.
    """

    name = "native"
    metric = "native"
    num_streams = 2
    hand_stream = (0, 1)
    plot = "vector"

    def __init__(self, sizes: GeometrySizes, hidden: int = 256, tokens_per_frame: int = 2,
                 embodiment_dim: int = 32) -> None:
        super().__init__(sizes)
        J, D = sizes.native_dim, sizes.dim
        self.tokens_per_frame = tokens_per_frame
        self.embodiment_embed = nn.Embedding(sizes.num_embodiments, embodiment_dim)
        self.tokenizer = nn.Sequential(nn.Linear(J + embodiment_dim, hidden), nn.GELU(),
                                       nn.Linear(hidden, tokens_per_frame * D))
        self.hand_embed = nn.Parameter(torch.empty(2, D))
        nn.init.trunc_normal_(self.hand_embed, std=0.02)
        self.decoder_hand = nn.Embedding(2, 16)
        self.decoder = ResidualMLPDecoder(J, D, sizes.num_queries, cond_dim=embodiment_dim + 16, hidden=hidden)

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        q = _require(batch, "native", 4)
        B, _, _, J = q.shape
        if q.shape[1:3] != (2, 2) or J != self.sizes.native_dim:
            raise ValueError(f"batch['native'] must be (B, 2, 2, J={self.sizes.native_dim}), got {tuple(q.shape)}")
        mask = _hand_mask(batch, "native_mask", B)
        emb_id = _require(batch, "embodiment", 1)
        if emb_id.shape != (B,) or emb_id.dtype != torch.int64:
            raise ValueError(f"batch['embodiment'] must be ({B},) int64, got {emb_id.dtype} {tuple(emb_id.shape)}")
        n = self.sizes.num_embodiments
        if emb_id.numel() and (int(emb_id.min()) < 0 or int(emb_id.max()) >= n):
            raise ValueError(f"batch['embodiment'] ids must lie in [0, {n}) (num_embodiments), got "
                             f"{emb_id.unique().tolist()}")
        q = _zero_invalid(q.float(), mask)
        emb = self.embodiment_embed(emb_id)  # (B, E)
        x = torch.cat([q, emb[:, None, None].expand(-1, 2, 2, -1)], dim=-1)
        tokens = self.tokenizer(x).reshape(B, 2, 2, self.tokens_per_frame, -1) + self.hand_embed[None, None, :, None]
        return FrameSet(tokens, mask, {"native": q}, {"embodiment": emb_id})

    def decode(self, frames: FrameSet, latent: Tensor) -> Tensor:
        start = frames.data["native"][:, 0]  # (M, H, J)
        M, H = start.shape[:2]
        lat = latent[:, list(self.hand_stream)]
        emb = self.embodiment_embed(frames.static["embodiment"])[:, None].expand(-1, H, -1)
        hand = self.decoder_hand(torch.arange(H, device=start.device))[None].expand(M, -1, -1)
        cond = torch.cat([emb, hand], dim=-1).flatten(0, 1).to(lat.dtype)
        return self.decoder(start.flatten(0, 1).to(lat.dtype), lat.flatten(0, 1), cond).reshape(start.shape)

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        return _masked_mse(pred, frames.data["native"][:, 1], frames.pair_mask)

    def copy_error(self, frames: FrameSet) -> Tensor:
        q = frames.data["native"]
        return _masked_mse(q[:, 0], q[:, 1], frames.pair_mask)

    def source(self, frames: FrameSet) -> Tensor:
        return frames.data["native"][:, 0]

    def target(self, frames: FrameSet) -> Tensor:
        return frames.data["native"][:, 1]


class OPFAOutput(NamedTuple):
    """OPFA on every (frame, hand) cloud: ``quantized`` (B, 2, H, T, D); ``indices`` (B, 2, H, T), -1 where invalid;
    ``recon`` (B, 2, H, N, 3); ``error`` (B, 2, H) Chamfer to the frame's own cloud, 0 where invalid; ``mask``
    (B, 2, H); ``points`` (B, 2, H, N, 3) the inputs (invalid zeroed); ``vq`` the codebook's output."""

    quantized: Tensor
    indices: Tensor
    recon: Tensor
    error: Tensor
    mask: Tensor
    points: Tensor
    vq: QuantizerOutput


class OPFAGeometry(GeometryVariant):
    """OPFA: a per-frame, per-hand point-cloud VQ autoencoder (no transition, no visual latent of its own).

    Each valid cloud -> point-encoder tokens (T = 8) -> projected to D = 128 -> quantised with the geometric
    codebook (K = 8) -> flattened (8 x 128 = the 1024-d embedding of App. B) -> folding decoder -> the same cloud,
    trained by Chamfer. The module logs its diagnostics against the goal frame: reconstruction from its own codes,
    from codes shuffled across the batch, and the copy-the-start Chamfer.

    Args:
        sizes: needs ``point_dim``, ``point_tokens``, ``num_points``.
        hidden: folding-decoder width.
        chunk_size: Chamfer block size.
    """

    name = "opfa"
    metric = "chamfer"
    num_streams = 0
    transition = False
    uses_point_encoder = True
    plot = "points"

    def __init__(self, sizes: GeometrySizes, hidden: int = 128, chunk_size: int = 256) -> None:
        super().__init__(sizes)
        if sizes.point_dim is None or sizes.point_tokens is None:
            raise ValueError("geometry 'opfa' needs a point_encoder (point_dim / point_tokens unset)")
        self.chunk_size = chunk_size
        self.proj = nn.Linear(sizes.point_dim, sizes.dim)
        self.decoder = FoldingDecoder(sizes.point_tokens * sizes.dim, sizes.num_points, hidden)

    @property
    def embedding_dim(self) -> int:
        """Width of one flattened per-frame, per-hand embedding (App. B: 1024)."""
        return self.sizes.point_tokens * self.sizes.dim

    def decode_codes(self, quantized: Tensor) -> Tensor:
        """(..., T, D) quantised tokens -> (..., N, 3) clouds."""
        lead = quantized.shape[:-2]
        return self.decoder(quantized.flatten(-2).reshape(-1, self.embedding_dim)).reshape(*lead, -1, 3)

    def autoencode(self, batch: Mapping[str, Any], point_encoder: nn.Module, codebook: VectorQuantizer, *,
                   update: bool) -> OPFAOutput:
        pts = _require(batch, "points", 5)
        B, _, H, N, C = pts.shape
        if pts.shape[1:3] != (2, 2) or C != 3:
            raise ValueError(f"batch['points'] must be (B, 2, 2, N, 3), got {tuple(pts.shape)}")
        if N != self.sizes.num_points:
            raise ValueError(f"opfa decodes {self.sizes.num_points} points (num_points) but the batch has {N}")
        mask = _hand_mask(batch, "points_mask", B)
        pts = _zero_invalid(pts.float(), mask)
        enc = point_encoder(pts.reshape(-1, N, 3), mask.reshape(-1))  # (B*2*H, T, C)
        z = self.proj(enc).reshape(B, 2, H, enc.shape[1], -1)
        vq = codebook(z, mask[..., None].expand(*mask.shape, z.shape[3]), update=update, reduction="none")
        recon = self.decode_codes(vq.quantized)
        error = chamfer_per_hand(recon.flatten(1, 2), pts.flatten(1, 2), mask.flatten(1), self.chunk_size)
        error = error.reshape(B, 2, H)
        return OPFAOutput(vq.quantized, vq.indices, recon, error, mask, pts, vq)


GEOMETRY_VARIANTS: dict[str, type[GeometryVariant]] = {
    cls.name: cls
    for cls in (PointsSharedGeometry, NoGeometry, HandMotionGeometry, NativeGeometry, OPFAGeometry)
}


def build_geometry(name: str, sizes: GeometrySizes, **kwargs: Any) -> GeometryVariant:
    """Build a variant by its config name (``points_shared``, ``none``, ``hand_motion``, ``native``, ``opfa``)."""
    if name not in GEOMETRY_VARIANTS:
        raise ValueError(f"unknown geometry variant {name!r}; choose one of {sorted(GEOMETRY_VARIANTS)}")
    return GEOMETRY_VARIANTS[name](sizes, **kwargs)
