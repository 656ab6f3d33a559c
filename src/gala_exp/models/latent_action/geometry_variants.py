"""Geometry variants of the stage-1 latent action model: GALA and its ablations as config swaps (docs/design.md §8).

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

Each variant also owns what makes it differ at the module level, so `LatentActionModule` has no per-variant code::

    GeometryVariant            hooks the module calls: check_components, run, losses, diagnostics, embeddings,
    │                          latent_spec, figure_data
    ├─ TransitionGeometry      the latent-action objective: run = LatentActionModule.transition (visual and
    │  │                      geometric tokens of the pair through the transformer); none, points_shared
    │  └─ PerHandGeometry      two per-hand streams regressing a vector per hand; hand_motion, native
    └─ OPFAGeometry            a per-frame autoencoder: run = its own autoencode (no transformer, no visual branch)

Tensor layout throughout: ``(M, 2, H, ...)`` = (sample, frame start|goal, hand left|right, ...), H = 2.

*Readings* (configurable where it matters): a shared latent is decoded once per hand with a hand embedding; METIS'
motion is the keypoint pair in the start frame's wrist frame (the goal's wrist slot is the wrist displacement;
``HandMotionGeometry``); Native Kinematics tokenises each
frame's padded joint vector with an embodiment embedding; OPFA flattens its 8 quantised tokens to the 1024-d
embedding of App. B.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, NamedTuple

import torch
from torch import Tensor, nn

from gala_exp.batch import SIDES
from gala_exp.geometry.chamfer import chamfer_distance
from gala_exp.models.components.decoders import FoldingDecoder, PointOffsetDecoder, ResidualMLPDecoder
from gala_exp.models.components.quantizer import QuantizerOutput, VectorQuantizer

__all__ = [
    "GEOMETRY_VARIANTS",
    "FigureData",
    "FrameSet",
    "GeometrySizes",
    "GeometryVariant",
    "HandMotionGeometry",
    "LatentBranch",
    "NativeGeometry",
    "NoGeometry",
    "OPFAGeometry",
    "OPFAOutput",
    "PerHandGeometry",
    "PointsSharedGeometry",
    "Transition",
    "TransitionGeometry",
    "build_geometry",
    "chamfer_per_hand",
    "masked_mean",
]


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
    ``static``: per-sample tensors without a frame axis, each (M, ...); ``token_mask`` (M, 2, H, T) bool or None:
    which tokens of a valid (frame, hand) may be attended (None: all of them; METIS masks its empty keypoint slots).
    """

    tokens: Tensor
    mask: Tensor
    data: dict[str, Tensor] = field(default_factory=dict)
    static: dict[str, Tensor] = field(default_factory=dict)
    token_mask: Tensor | None = None

    @property
    def key_mask(self) -> Tensor:
        """(M, 2, H, T) bool: the tokens the transformer may attend (valid hand and, if given, ``token_mask``)."""
        m = self.mask[..., None].expand(*self.mask.shape, self.tokens.shape[3])
        return m if self.token_mask is None else m & self.token_mask

    @property
    def pair_mask(self) -> Tensor:
        """(M, H) bool: the hand is valid in both frames, so the transition has a target."""
        return self.mask[:, 0] & self.mask[:, 1]

    def flip(self) -> FrameSet:
        """The time-reversed pair (goal becomes the start)."""
        return replace(self, tokens=self.tokens.flip(1), mask=self.mask.flip(1),
                       data={k: v.flip(1) for k, v in self.data.items()},
                       token_mask=None if self.token_mask is None else self.token_mask.flip(1))

    def cat(self, other: FrameSet) -> FrameSet:
        """Concatenate along the sample axis."""
        if (self.token_mask is None) != (other.token_mask is None):
            raise ValueError("FrameSet.cat: one frame set has a token_mask and the other none")
        return FrameSet(
            torch.cat([self.tokens, other.tokens]), torch.cat([self.mask, other.mask]),
            {k: torch.cat([v, other.data[k]]) for k, v in self.data.items()},
            {k: torch.cat([v, other.static[k]]) for k, v in self.static.items()},
            None if self.token_mask is None else torch.cat([self.token_mask, other.token_mask]),
        )

    def take(self, index: Tensor | slice) -> FrameSet:
        """Select samples."""
        return FrameSet(self.tokens[index], self.mask[index], {k: v[index] for k, v in self.data.items()},
                        {k: v[index] for k, v in self.static.items()},
                        None if self.token_mask is None else self.token_mask[index])


def _require(batch: Mapping[str, Any], key: str, ndim: int, dtype: torch.dtype | None = None) -> Tensor:
    if key not in batch:
        raise KeyError(f"batch has no {key!r} (required by this geometry variant; docs/design.md §3)")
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


def _slot_masked_mse(pred: Tensor, target: Tensor, slot_mask: Tensor, mask: Tensor) -> Tensor:
    """(M, H, K, C) x (M, H, K, C) -> (M, H) mean squared error over the valid slots only.

    Per hand: the squared error averaged over the C coordinates of each slot, then over the slots where
    ``slot_mask`` (M, H, K) is True (a gripper's 3 slots count as much as a dexterous hand's 11: each hand weighs
    the same, whatever its slot count); 0 where ``mask`` (M, H) is False or the hand has no valid slot. Nothing an
    invalid slot holds (NaN included) reaches the value or its gradient.
    """
    m = slot_mask & mask[..., None]
    err = torch.where(m[..., None], pred.float() - target.float(), torch.zeros((), device=pred.device))
    per_slot = err.pow(2).mean(-1)  # (M, H, K)
    return per_slot.sum(-1) / m.sum(-1).clamp_min(1)


def chamfer_per_hand(a: Tensor, b: Tensor, mask: Tensor, chunk_size: int) -> Tensor:
    """(M, H, N, 3) x (M, H, N', 3) -> (M, H) masked Chamfer (float32 regardless of autocast)."""
    M, H = mask.shape
    cd = chamfer_distance(a.flatten(0, 1).float(), b.flatten(0, 1).float(), mask.reshape(-1),
                          chunk_size=chunk_size, reduction="none")
    return cd.reshape(M, H)


def masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    """Mean of ``x`` over ``mask``; 0 (still attached to the graph) when nothing is valid."""
    x = x.float()
    return torch.where(mask, x, torch.zeros_like(x)).sum() / mask.sum().clamp_min(1)


class FigureData(NamedTuple):
    """What :meth:`LatentActionModule.reconstruction_figure` draws: ``source``, ``target``, ``pred`` (M, H, ...) (clouds
    or vectors per hand), ``error`` (M, H), ``valid`` (M, H) bool (the prediction has a target: false draws the hand
    as absent), ``label`` the name of ``pred`` in the titles, ``source_valid`` (M, H) bool or None (= ``valid``):
    the start is data (OPFA reconstructs a goal whose start may be absent). ``source_points`` / ``target_points``
    (M, H, N) bool or None (= every point): which points of a cloud are data — METIS's empty keypoint slots are
    zeros, not points at the origin; the prediction is drawn on the target's points (the loss's slots)."""

    source: Tensor
    target: Tensor
    pred: Tensor
    error: Tensor
    valid: Tensor
    label: str
    source_valid: Tensor | None = None
    source_points: Tensor | None = None
    target_points: Tensor | None = None


class GeometryVariant(nn.Module):
    """What every variant tells the :class:`~.module.LatentActionModule`; the module has no per-variant code.

    Class attributes: ``name`` (config name), ``metric`` (the error's name in logs: ``chamfer``, ``keypoints``,
    ``native``, or None), ``has_geometric_latent`` (needs the geometric codebook), ``uses_point_encoder``, ``plot``
    (``points``, ``vector``, None).

    The model-facing hooks take ``model``, the LatentActionModule that owns the shared components (encoders,
    codebooks, transformer, visual decoder, loss weights); a variant never stores it. Two families implement them:
    :class:`TransitionGeometry` (the latent-action objective on the pair, through the module's transformer) and
    :class:`OPFAGeometry` (a per-frame autoencoder).
    """

    name: ClassVar[str]
    metric: ClassVar[str | None] = None
    has_geometric_latent: ClassVar[bool] = False
    uses_point_encoder: ClassVar[bool] = False
    plot: ClassVar[str | None] = None

    def __init__(self, sizes: GeometrySizes) -> None:
        super().__init__()
        self.sizes = sizes

    def check_components(self, *, visual: bool, transformer: nn.Module | None, latent_dim: int) -> None:
        """Raise ValueError when the module's visual branch (``visual``: present) or ``transformer`` do not fit."""
        raise NotImplementedError(f"geometry {self.name!r} has no check_components()")

    def run(self, model, batch: Mapping[str, Any], *, update: bool, backward: bool, decode: bool = True):
        """One pass over ``batch`` (``update``: codebook statistics; ``backward``: add the time-reversed pair;
        ``decode``: also decode and measure the errors) -> the pass's output, which the other hooks read."""
        raise NotImplementedError(f"geometry {self.name!r} has no run()")

    def losses(self, model, out) -> tuple[Tensor, dict[str, Tensor], dict[str, dict[str, Tensor]]]:
        """-> (weighted total, named loss terms, codebook statistics per codebook)."""
        raise NotImplementedError(f"geometry {self.name!r} has no losses()")

    def diagnostics(self, model, out, perm: Tensor) -> dict[str, tuple[Tensor, Tensor]]:
        """Collapse diagnostics ``{name: (values, mask)}`` with own codes, codes borrowed along ``perm`` (B,) and the
        copy-the-start baseline; {} for a batch of one."""
        raise NotImplementedError(f"geometry {self.name!r} has no diagnostics()")

    def embeddings(self, model, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """:meth:`LatentActionModule.encode`'s output (see there)."""
        raise NotImplementedError(f"geometry {self.name!r} has no embeddings()")

    def latent_spec(self, model) -> dict[str, tuple[int, ...]]:
        """Shape (without the batch axis) of every embedding :meth:`embeddings` returns."""
        raise NotImplementedError(f"geometry {self.name!r} has no latent_spec()")

    def figure_data(self, model, batch: Mapping[str, Any]) -> FigureData | None:
        """The clouds or vectors to draw, None when the variant has no geometric stream."""
        raise NotImplementedError(f"geometry {self.name!r} has no figure_data()")


@dataclass
class LatentBranch:
    """One latent of a :class:`Transition` (visual or geometric): its codes, validity and decoder error."""

    vq: QuantizerOutput
    valid: Tensor  # (M,) visual / (M, S) geometric: the latent has a target
    latent_mask: Tensor  # (M, Q) / (M, S, Q): the same per latent token
    pred: Tensor | None  # decoder output
    err: Tensor | None  # (M, V) per view / (M, H) per hand
    err_mask: Tensor  # where err counts


@dataclass
class Transition:
    """One transition pass over ``directions`` x ``size`` samples (forward pairs first, then time-reversed ones)."""

    size: int
    directions: int
    visual: LatentBranch | None
    geometric: LatentBranch | None
    vis_src: Tensor | None  # (M, V, P, F) features of the transition's first frame
    vis_tgt: Tensor | None  # (M, V, P, F) stop-gradient (target) features of its second frame
    vis_copy: Tensor | None  # (M, V, P, F) target features of its first frame: the copy-the-start baseline
    view_mask: Tensor | None  # (M, V)
    frames: FrameSet | None


class TransitionGeometry(GeometryVariant):
    """A latent-action variant (all but OPFA): per-frame tokens go with the visual tokens through the module's
    spatio-temporal transformer (:meth:`LatentActionModule.transition`), and the latents decode the other frame.

    Class attributes: ``num_streams`` S (geometric latent streams), ``hand_stream`` (which stream each hand's tokens
    belong to), ``data_key`` (the ``FrameSet.data`` entry, (M, 2, H, ...), that is decoded and drawn). The
    per-variant part is the geometric stream: :meth:`frames`, :meth:`decode`, :meth:`error`, ...
    """

    num_streams: ClassVar[int] = 0
    hand_stream: ClassVar[tuple[int, ...]] = ()
    data_key: ClassVar[str | None] = None

    @property
    def has_geometric_latent(self) -> bool:  # type: ignore[override]
        return self.num_streams > 0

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
        return frames.data[self.data_key][:, 1]

    def source(self, frames: FrameSet) -> Tensor:
        """Frame-0 values, (M, H, ...) (for pictures)."""
        return frames.data[self.data_key][:, 0]

    def stream_mask(self, frames: FrameSet) -> Tensor:
        """(M, S) bool: the stream has a target in this transition (else its latent is masked out)."""
        pair = frames.pair_mask
        cols = [pair[:, [h for h, s in enumerate(self.hand_stream) if s == k]].any(dim=1)
                for k in range(self.num_streams)]
        return torch.stack(cols, dim=1)

    def stream_spec(self, shape: tuple[int, int]) -> dict[str, tuple[int, ...]]:
        """Shapes of the geometric embeddings, given one stream's latent ``shape`` (Q, D); none here."""
        return {}

    def stream_embeddings(self, quantized: Tensor, indices: Tensor, valid: Tensor) -> dict[str, Tensor]:
        """The geometric part of :meth:`embeddings` from ``quantized`` (B, S, Q, D), ``indices`` (B, S, Q),
        ``valid`` (B, S); none here."""
        return {}

    # ------------------------------------------------------------------ model-facing hooks
    def check_components(self, *, visual: bool, transformer: nn.Module | None, latent_dim: int) -> None:
        if transformer is None:
            raise ValueError(f"geometry {self.name!r} needs the spatio-temporal transformer")
        if not visual and self.num_streams == 0:
            raise ValueError("geometry 'none' without a visual branch leaves nothing to learn")
        if transformer.dim != latent_dim:
            raise ValueError(f"transformer.dim {transformer.dim} != latent_dim {latent_dim}")
        if self.num_streams > transformer.max_geometric_streams:
            raise ValueError(f"geometry {self.name!r} has {self.num_streams} streams; set the transformer's "
                             f"max_geometric_streams >= {self.num_streams}")

    def run(self, model, batch: Mapping[str, Any], *, update: bool, backward: bool, decode: bool = True
            ) -> Transition:
        return model.transition(batch, update=update, backward=backward, decode=decode)

    def losses(self, model, tr: Transition) -> tuple[Tensor, dict[str, Tensor], dict[str, dict[str, Tensor]]]:
        w, B = model.loss_weights, tr.size
        terms: dict[str, Tensor] = {}
        total = torch.zeros((), device=model.device)
        directions = [("forward", slice(0, B)), ("backward", slice(B, 2 * B))][: tr.directions]
        for d, sl in directions:
            part = torch.zeros((), device=model.device)
            if tr.visual is not None:
                terms[f"{d}/visual"] = masked_mean(tr.visual.err[sl], tr.visual.err_mask[sl])
                terms[f"{d}/vq_visual"] = masked_mean(tr.visual.vq.loss[sl], tr.visual.latent_mask[sl])
                part = part + w["visual"] * terms[f"{d}/visual"] + w["vq"] * terms[f"{d}/vq_visual"]
            if tr.geometric is not None:
                m = self.metric
                terms[f"{d}/{m}"] = masked_mean(tr.geometric.err[sl], tr.geometric.err_mask[sl])
                terms[f"{d}/vq_geometric"] = masked_mean(tr.geometric.vq.loss[sl], tr.geometric.latent_mask[sl])
                part = part + w[m] * terms[f"{d}/{m}"] + w["vq"] * terms[f"{d}/vq_geometric"]
            total = total + w[d] * part
        stats = {}
        if tr.visual is not None:
            stats["visual"] = tr.visual.vq.stats
        if tr.geometric is not None:
            stats["geometric"] = tr.geometric.vq.stats
        return total, terms, stats

    @torch.no_grad()
    def diagnostics(self, model, tr: Transition, perm: Tensor) -> dict[str, tuple[Tensor, Tensor]]:
        """Forward-direction errors with own, shuffled and no (copy-the-start) codes. The borrowed codes reach the
        decoder through ``model.decoder_latent``, as the own ones did (a negative control's cut applies to both)."""
        B = tr.size
        if B < 2:
            return {}
        perm = perm.to(model.device)
        out: dict[str, tuple[Tensor, Tensor]] = {}
        if tr.visual is not None:
            decoder = model.visual_decoder
            src, tgt, vm = tr.vis_src[:B], tr.vis_tgt[:B], tr.view_mask[:B]
            shuffled = decoder(src, vm, model.decoder_latent(tr.visual.vq.quantized[:B][perm], B))
            m = vm & tr.visual.valid[:B][perm][:, None]  # entries whose borrowed code is a real one
            out["visual_pred"] = (tr.visual.err[:B], m)
            copy_err = decoder.error(tr.vis_copy[:B].float(), tgt.float(), vm)  # in target space
            out["visual_copy"] = (copy_err, m)
            out["visual_shuffled"] = (decoder.error(shuffled.float(), tgt.float(), vm), m)
        if tr.geometric is not None:
            frames = tr.frames.take(slice(0, B))
            shuffled = self.decode(frames, model.decoder_latent(tr.geometric.vq.quantized[:B][perm], B))
            src_valid = tr.geometric.valid[:B][perm][:, list(self.hand_stream)]  # (B, H)
            m = frames.pair_mask & src_valid
            name = self.metric
            out[f"{name}_pred"] = (tr.geometric.err[:B], m)
            out[f"{name}_copy"] = (self.copy_error(frames), m)
            out[f"{name}_shuffled"] = (self.error(shuffled, frames), m)
        return out

    def embeddings(self, model, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        tr = self.run(model, batch, update=False, backward=False, decode=False)
        out: dict[str, Tensor] = {}
        if tr.visual is not None:
            out.update(visual=tr.visual.vq.quantized.float(), visual_indices=tr.visual.vq.indices,
                       visual_mask=tr.visual.valid)
        if tr.geometric is not None:
            out.update(self.stream_embeddings(tr.geometric.vq.quantized.float(), tr.geometric.vq.indices,
                                              tr.geometric.valid))
        return out

    def latent_spec(self, model) -> dict[str, tuple[int, ...]]:
        spec: dict[str, tuple[int, ...]] = {}
        if model.has_visual:
            spec["visual"] = (model.transformer.num_visual_queries, model.latent_dim)
        spec.update(self.stream_spec((model.transformer.num_geometric_queries, model.latent_dim)))
        return spec

    def figure_data(self, model, batch: Mapping[str, Any]) -> FigureData | None:
        tr = self.run(model, batch, update=False, backward=False)
        return FigureData(self.source(tr.frames), self.target(tr.frames), tr.geometric.pred, tr.geometric.err,
                          tr.frames.pair_mask, "predicted goal")


class PerHandGeometry(TransitionGeometry):
    """Per-hand latent streams (METIS, Native Kinematics): S = 2, hand h -> stream h; the two hands share one
    codebook. Each hand's goal vector ``data[data_key]`` is regressed (masked MSE). Embeddings per side (``left``,
    ``right``) and stacked (``geometric`` (B, 2, Q, D))."""

    num_streams = 2
    hand_stream = (0, 1)

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        return _masked_mse(pred, frames.data[self.data_key][:, 1], frames.pair_mask)

    def copy_error(self, frames: FrameSet) -> Tensor:
        x = frames.data[self.data_key]
        return _masked_mse(x[:, 0], x[:, 1], frames.pair_mask)

    def stream_spec(self, shape: tuple[int, int]) -> dict[str, tuple[int, ...]]:
        return {side: shape for side in SIDES}

    def stream_embeddings(self, quantized: Tensor, indices: Tensor, valid: Tensor) -> dict[str, Tensor]:
        out: dict[str, Tensor] = {}
        for h, side in enumerate(SIDES):
            out.update({side: quantized[:, h], f"{side}_indices": indices[:, h], f"{side}_mask": valid[:, h]})
        out.update(geometric=quantized, geometric_indices=indices, geometric_mask=valid)
        return out


class NoGeometry(TransitionGeometry):
    """GALA w/o PC: no geometric stream; the model is its visual branch alone."""

    name = "none"

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        raise RuntimeError("the 'none' geometry variant has no geometric frames")

    def figure_data(self, model, batch: Mapping[str, Any]) -> None:
        return None


class PointsSharedGeometry(TransitionGeometry):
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
    data_key = "points"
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

    def stream_spec(self, shape: tuple[int, int]) -> dict[str, tuple[int, ...]]:
        return {"geometric": shape}

    def stream_embeddings(self, quantized: Tensor, indices: Tensor, valid: Tensor) -> dict[str, Tensor]:
        return {"geometric": quantized[:, 0], "geometric_indices": indices[:, 0], "geometric_mask": valid[:, 0]}


class HandMotionGeometry(PerHandGeometry):
    """METIS: per-hand latents from the keypoint motion of the pair (one token per keypoint and frame); the decoder
    regresses the goal keypoints of each hand from its start keypoints and its own latent (MSE).

    Empty keypoint slots (``keypoints_slot_mask`` False: a gripper has 3 of the 11) are neither attended nor
    scored: their tokens are masked out of the transformer's keys (``FrameSet.token_mask``), their inputs are
    zeroed before tokenising, and the error is the squared error averaged over the goal's valid slots of each hand
    (:func:`_slot_masked_mse`), then, in the loss, over the hands valid in both frames (``masked_mean``): every
    hand weighs the same whatever its slot count, and every valid slot of a hand the same.

    Keypoint frame (*reading*, ``keypoint_frame``; App. B says "wrist/MCP/fingertip keypoint motion"): ``"start"``
    (default) reads ``keypoints_in_start``, both frames in the START frame's wrist frame, so the goal's wrist slot
    is the wrist's displacement ``R_start^T (p_goal - p_start)`` (canonical axes, x ``point_scale``) and its
    fingertips carry the wrist motion too. The wrist pose comes from the state (inspire; xhand's 21-d layout), the
    arm's FK (gr1_fourier, panda_gripper, robotiq_2f85) or the sidecar's palm frame (human_hand); where it is
    unknown (xhand's 12-/18-d layouts) the goal keeps its own-frame keypoints and its wrist slot is masked
    (``data.clouds``). ``"own"`` reads ``keypoints``, each frame in its own wrist frame (the wrist slot is always
    zero, so wrist motion is invisible: the earlier reading, kept for comparison).

    Args:
        sizes: needs ``num_keypoints``.
        hidden: decoder width.
        keypoint_frame: ``"start"`` | ``"own"`` (above).
    """

    name = "hand_motion"
    metric = "keypoints"
    data_key = "keypoints"
    plot = "points"

    KEYPOINT_FRAMES: ClassVar[dict[str, tuple[str, str]]] = {
        "start": ("keypoints_in_start", "keypoints_in_start_slot_mask"),
        "own": ("keypoints", "keypoints_slot_mask"),
    }

    def __init__(self, sizes: GeometrySizes, hidden: int = 256, keypoint_frame: str = "start") -> None:
        super().__init__(sizes)
        if keypoint_frame not in self.KEYPOINT_FRAMES:
            raise ValueError(f"hand_motion: keypoint_frame must be one of {sorted(self.KEYPOINT_FRAMES)}, got "
                             f"{keypoint_frame!r}")
        self.keypoint_frame = keypoint_frame
        K, D = sizes.num_keypoints, sizes.dim
        self.proj = nn.Linear(3, D)
        self.keypoint_embed = nn.Parameter(torch.empty(K, D))
        self.hand_embed = nn.Parameter(torch.empty(2, D))
        for p in (self.keypoint_embed, self.hand_embed):
            nn.init.trunc_normal_(p, std=0.02)
        self.decoder_hand = nn.Embedding(2, 16)
        self.decoder = ResidualMLPDecoder(K * 3, D, sizes.num_queries, cond_dim=16, hidden=hidden)

    def frames(self, batch: Mapping[str, Any], point_encoder: nn.Module | None) -> FrameSet:
        kp_key, slot_key = self.KEYPOINT_FRAMES[self.keypoint_frame]
        kp = _require(batch, kp_key, 5)
        B, _, _, K, _ = kp.shape
        if kp.shape[1:3] != (2, 2) or kp.shape[-1] != 3 or K != self.sizes.num_keypoints:
            raise ValueError(f"batch[{kp_key!r}] must be (B, 2, 2, K={self.sizes.num_keypoints}, 3), "
                             f"got {tuple(kp.shape)}")
        slots = _require(batch, slot_key, 4, torch.bool)
        if slots.shape != kp.shape[:4]:
            raise ValueError(f"batch[{slot_key!r}] must be (B, 2, 2, K) = {tuple(kp.shape[:4])}, got "
                             f"{tuple(slots.shape)}")
        # a hand counts only where it has a valid slot; its empty slots are zeros and never attended
        mask = _hand_mask(batch, "keypoints_mask", B) & slots.any(-1)
        slots = slots & mask[..., None]
        kp = _zero_invalid(kp.float(), slots)
        tokens = self.proj(kp) + self.keypoint_embed + self.hand_embed[None, None, :, None]
        return FrameSet(tokens, mask, {"keypoints": kp, "slot_mask": slots}, token_mask=slots)

    def decode(self, frames: FrameSet, latent: Tensor) -> Tensor:
        start = frames.data["keypoints"][:, 0]  # (M, H, K, 3), empty slots zero
        M, H = start.shape[:2]
        lat = latent[:, list(self.hand_stream)]
        hand = self.decoder_hand(torch.arange(H, device=start.device)).repeat(M, 1)
        pred = self.decoder(start.flatten(0, 1).flatten(1).to(lat.dtype), lat.flatten(0, 1), hand.to(lat.dtype))
        return pred.reshape(start.shape)

    def error(self, pred: Tensor, frames: FrameSet) -> Tensor:
        """(M, H) squared error over the goal's valid slots (:func:`_slot_masked_mse`), 0 where the pair is invalid."""
        kp, slots = frames.data["keypoints"], frames.data["slot_mask"]
        return _slot_masked_mse(pred, kp[:, 1], slots[:, 1], frames.pair_mask)

    def copy_error(self, frames: FrameSet) -> Tensor:
        """The copy-the-start baseline over the same slots as :meth:`error`."""
        kp, slots = frames.data["keypoints"], frames.data["slot_mask"]
        return _slot_masked_mse(kp[:, 0], kp[:, 1], slots[:, 1], frames.pair_mask)

    def figure_data(self, model, batch: Mapping[str, Any]) -> FigureData | None:
        tr = self.run(model, batch, update=False, backward=False)
        slots = tr.frames.data["slot_mask"]
        return FigureData(self.source(tr.frames), self.target(tr.frames), tr.geometric.pred, tr.geometric.err,
                          tr.frames.pair_mask, "predicted goal", source_points=slots[:, 0], target_points=slots[:, 1])


class NativeGeometry(PerHandGeometry):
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
    data_key = "native"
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
    has_geometric_latent = True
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

    # ------------------------------------------------------------------ model-facing hooks
    def check_components(self, *, visual: bool, transformer: nn.Module | None, latent_dim: int) -> None:
        if visual or transformer is not None:
            raise ValueError(f"geometry {self.name!r} is a per-frame autoencoder without a visual latent: set "
                             "visual_encoder, visual_codebook, visual_decoder and transformer to null")

    def run(self, model, batch: Mapping[str, Any], *, update: bool, backward: bool, decode: bool = True
            ) -> OPFAOutput:
        """Every frame on its own (``backward`` and ``decode`` do not apply: there is no pair to reverse, and the
        reconstruction is the objective)."""
        return self.autoencode(batch, model.point_encoder, model.geometric_codebook, update=update)

    def losses(self, model, out: OPFAOutput) -> tuple[Tensor, dict[str, Tensor], dict[str, dict[str, Tensor]]]:
        w = model.loss_weights
        token_mask = out.mask[..., None].expand_as(out.indices)
        terms = {"recon/chamfer": masked_mean(out.error, out.mask),
                 "vq_geometric": masked_mean(out.vq.loss, token_mask)}
        total = w["chamfer"] * terms["recon/chamfer"] + w["vq"] * terms["vq_geometric"]
        return total, terms, {"geometric": out.vq.stats}

    @torch.no_grad()
    def diagnostics(self, model, out: OPFAOutput, perm: Tensor) -> dict[str, tuple[Tensor, Tensor]]:
        """Against the goal frame: its own reconstruction, one from another sample's goal codes (``perm``), and the
        copy-the-start Chamfer."""
        B = out.mask.shape[0]
        if B < 2:
            return {}
        perm = perm.to(model.device)
        goal_valid = out.mask[:, 1]
        m = goal_valid & out.mask[:, 0] & goal_valid[perm]
        shuffled = self.decode_codes(out.quantized[:, 1][perm])
        return {
            "chamfer_pred": (out.error[:, 1], m),
            "chamfer_copy": (chamfer_per_hand(out.points[:, 0], out.points[:, 1], m, self.chunk_size), m),
            "chamfer_shuffled": (chamfer_per_hand(shuffled, out.points[:, 1], m, self.chunk_size), m),
        }

    def embeddings(self, model, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        o = self.run(model, batch, update=False, backward=False)
        return {"geometric": o.quantized.flatten(-2).float(), "geometric_indices": o.indices, "geometric_mask": o.mask}

    def latent_spec(self, model) -> dict[str, tuple[int, ...]]:
        return {"geometric": (2, 2, self.embedding_dim)}

    def figure_data(self, model, batch: Mapping[str, Any]) -> FigureData:
        o = self.run(model, batch, update=False, backward=False)
        return FigureData(o.points[:, 0], o.points[:, 1], o.recon[:, 1], o.error[:, 1], o.mask[:, 1],
                          "reconstructed goal", source_valid=o.mask[:, 0])


GEOMETRY_VARIANTS: dict[str, type[GeometryVariant]] = {
    cls.name: cls
    for cls in (PointsSharedGeometry, NoGeometry, HandMotionGeometry, NativeGeometry, OPFAGeometry)
}


def build_geometry(name: str, sizes: GeometrySizes, **kwargs: Any) -> GeometryVariant:
    """Build a variant by its config name (``points_shared``, ``none``, ``hand_motion``, ``native``, ``opfa``)."""
    if name not in GEOMETRY_VARIANTS:
        raise ValueError(f"unknown geometry variant {name!r}; choose one of {sorted(GEOMETRY_VARIANTS)}")
    return GEOMETRY_VARIANTS[name](sizes, **kwargs)
