"""Stage-1 latent action model (App. E-a, Table VI; docs/design.md §8), built from components: ablations are swaps.

::

    batch (docs/design.md §3)
      image (B, 2, V, 3, H, W) ──► visual encoder ──► patch features (B, 2, V, P, F) ──► proj + view embedding ─┐
      points / keypoints / native ──► geometry variant ──► tokens (B, 2, H, T, D) ────────────────────────────┤
                                                                                                               ▼
                          spatio-temporal transformer: 4 visual queries + 4 queries per geometric stream
                                       │ (B, 4, D)                              │ (B, S, 4, D)
                                 visual VQ (K = 16)                       geometric VQ (K = 8)
                                       │                                        │
          visual decoder(start features, z_v) ≈ sg[goal features]      variant decoder(start, z_g) ≈ goal
                          (MSE, masked by view)                   (Chamfer / MSE, masked by hand validity)

    The same weights run on the time-reversed pair (goal -> start): the backward transition (*reading*: weighted
    like the forward one, Table VI 1.0 / 1.0, and no constraint ties the two codes).

OPFA (``geometry=opfa``) is a per-frame autoencoder instead: no transformer, no visual branch (the probe pairs it
with GALA w/o PC's visual latent); see :class:`~.geometry_variants.OPFAGeometry`. The module has no per-variant
code: steps, losses, diagnostics, embeddings and figures go through the variant's hooks
(:class:`~.geometry_variants.GeometryVariant`), and the transition variants run :meth:`LatentActionModule.transition`.

Loss (per direction d in {forward, backward}, summed with ``loss_weights[d]``)::

    visual * L_visual + {chamfer | keypoints | native} * L_geometric + vq * (L_vq_visual + L_vq_geometric)

each term a mean over its valid entries (views with an image, hands valid in both frames, latents with a target).
The VQ terms contain the commitment coefficient beta (Table VI 0.25) inside the codebooks.

Collapse diagnostics (validation and test, docs/design.md §8): the decoders' error with the sample's own codes
(``*_pred``), with the codes of another sample of the batch (``*_shuffled``, a cyclic shift) and the copy-the-start
baseline (``*_copy``), each over the same entries. A latent that carries the sample's motion shows
``pred < copy`` and ``pred < shuffled``; ``pred ≈ shuffled`` means the codes are ignored (collapse).

Negative control (``latent_ablation``, a test tool, never set by conf/): ``"zeros"`` feeds every decoder zeros
instead of its codes, ``"shuffled"`` the codes of another sample of the batch (a fresh random derangement per
call). Either cuts the latent out of the reconstruction, so the diagnostics must then read ``pred ≈ shuffled`` and
:func:`gala_exp.eval.collapse.collapse_checks` must fail: the checks are shown to detect an unused latent on the
real module, not only on made-up numbers.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import pytorch_lightning as pl
import torch
from torch import Tensor, nn
from torchmetrics import MeanMetric

from gala_exp.models.components.quantizer import VectorQuantizer
from gala_exp.models.latent_action.geometry_variants import (
    FrameSet,
    GeometrySizes,
    GeometryVariant,
    LatentBranch,
    Transition,
    TransitionGeometry,
    build_geometry,
)

__all__ = ["DEFAULT_LOSS_WEIGHTS", "LATENT_ABLATIONS", "LatentActionModule", "random_derangement",
           "shuffle_permutation"]

# Table VI: Chamfer 1.0, forward/backward 1.0/1.0. *Reading*: the visual, keypoint, native and VQ weights are 1.0.
DEFAULT_LOSS_WEIGHTS: dict[str, float] = {
    "forward": 1.0, "backward": 1.0, "visual": 1.0, "chamfer": 1.0, "keypoints": 1.0, "native": 1.0, "vq": 1.0,
}
# `commitment` may ride along in the same mapping (conf/stage/stage1.yaml keeps all stage-1 weights together);
# it is applied inside the codebooks, so here it is only checked against them.
_EXTRA_WEIGHT_KEYS = ("commitment",)
#: ``latent_ablation`` values: None (the model), or the negative control's cut of the latent (module docstring).
LATENT_ABLATIONS = (None, "zeros", "shuffled")


def random_derangement(size: int, device: torch.device | None = None) -> Tensor:
    """(size,) int64 permutation without fixed points, drawn from the global torch RNG: a uniformly random
    ``size``-cycle (sample ``order[k]`` borrows from ``order[k + 1]``). For ``size`` < 2, the identity."""
    if size < 2:
        return torch.arange(size, device=device)
    order = torch.randperm(size, device=device)
    perm = torch.empty_like(order)
    perm[order] = torch.roll(order, -1)
    return perm


def shuffle_permutation(groups: Tensor | None, size: int) -> Tensor:
    """(B,) int64 derangement for the shuffled-codes diagnostic: sample i borrows the codes of ``perm[i]``.

    Consecutive frames of one episode have nearly the same motion, so borrowing codes from a sample of the same
    episode (likely for a cyclic shift whenever a batch holds pairs in id order) cannot tell a used latent from an
    ignored one. Sample i therefore takes the nearest sample after it, cyclically, from another ``groups`` value
    (e.g. another episode); a sample whose whole batch shares its group falls back to the cyclic shift by one.
    ``groups`` (B,) int64 or None (cyclic shift).
    """
    ar = torch.arange(size, device=groups.device if groups is not None else None)
    shift1 = torch.roll(ar, -1)
    if groups is None or size < 2:
        return shift1
    offsets = torch.arange(1, size, device=ar.device)  # candidate j = (i + o) % B, nearest first
    cand = (ar[:, None] + offsets[None]) % size  # (B, B - 1)
    other = groups[cand] != groups[:, None]
    first = other.float().argmax(dim=1)  # first True; 0 when none
    return torch.where(other.any(dim=1), cand[ar, first], shift1)


def _diagnostic_groups(batch: Mapping[str, Any]) -> Tensor | None:
    """(B,) int64 episode identity (dataset, episode) of a batch, or None if the batch does not say."""
    ep, ds = batch.get("episode"), batch.get("dataset")
    if not isinstance(ep, Tensor):
        return None
    ds = ds if isinstance(ds, Tensor) else torch.zeros_like(ep)
    return ds.long() * (int(ep.max()) + 1 if ep.numel() else 1) + ep.long()


class LatentActionModule(pl.LightningModule):
    """GALA's stage-1 latent action model and its ablations.

    Args:
        geometry: the geometry variant: a config name (``points_shared``, ``none``, ``hand_motion``, ``native``,
            ``opfa``), a callable ``(sizes=GeometrySizes) -> GeometryVariant`` (a Hydra ``_partial_`` node), or a
            built variant.
        visual_encoder: images -> patch tokens with ``out_dim`` (``ConvSmall`` / frozen ``DINOv2``); None for OPFA.
        point_encoder: one cloud -> tokens with ``out_dim`` and ``num_tokens``; only for the point variants.
        visual_codebook, geometric_codebook: :class:`VectorQuantizer` (Table VI: K = 16 and 8, dim 128).
        transformer: :class:`SpatioTemporalTransformer`; None for OPFA.
        visual_decoder: a :class:`VisualDecoder` or a callable ``(feature_dim, num_views, dim) -> VisualDecoder``.
        optimizer: ``params -> Optimizer`` (a ``_partial_`` AdamW from the stage config).
        scheduler: optional ``optimizer -> LRScheduler``, stepped every optimisation step.
        loss_weights: see :data:`DEFAULT_LOSS_WEIGHTS` (missing keys take those values; unknown keys are an error).
        latent_dim: D (Table VI: 128).
        num_views, num_points, num_keypoints, native_dim, num_embodiments: data sizes (the data config's).
        figure_samples: samples drawn by :meth:`reconstruction_figure`.
        latent_ablation: None, or a negative control's cut of the latent, ``"zeros"`` | ``"shuffled"`` (module
            docstring; transition variants only). Not a config key: tests pass it to the constructor. It adds no
            parameter or buffer, so the state_dict is the model's.
    """

    def __init__(
        self,
        geometry: str | Callable[..., GeometryVariant] | GeometryVariant,
        visual_encoder: nn.Module | None = None,
        point_encoder: nn.Module | None = None,
        visual_codebook: VectorQuantizer | None = None,
        geometric_codebook: VectorQuantizer | None = None,
        transformer: nn.Module | None = None,
        visual_decoder: nn.Module | Callable[..., nn.Module] | None = None,
        optimizer: Callable[[Iterable[nn.Parameter]], torch.optim.Optimizer] | None = None,
        scheduler: Callable[[torch.optim.Optimizer], Any] | None = None,
        loss_weights: Mapping[str, float] | None = None,
        latent_dim: int = 128,
        num_views: int = 1,
        num_points: int = 1024,
        num_keypoints: int = 21,
        native_dim: int = 24,
        num_embodiments: int = 1,
        figure_samples: int = 3,
        visual_target_momentum: float | None = None,
        latent_ablation: str | None = None,
    ) -> None:
        super().__init__()
        sizes = GeometrySizes(
            dim=latent_dim,
            num_queries=getattr(transformer, "num_geometric_queries", 0),
            point_dim=getattr(point_encoder, "out_dim", None),
            point_tokens=getattr(point_encoder, "num_tokens", None),
            num_points=num_points, num_keypoints=num_keypoints, native_dim=native_dim,
            num_embodiments=num_embodiments,
        )
        if isinstance(geometry, str):
            geometry = build_geometry(geometry, sizes)
        elif not isinstance(geometry, GeometryVariant):
            geometry = geometry(sizes=sizes)
        self.geometry: GeometryVariant = geometry
        if latent_ablation not in LATENT_ABLATIONS:
            raise ValueError(f"latent_ablation must be one of {LATENT_ABLATIONS}, got {latent_ablation!r}")
        if latent_ablation is not None and not isinstance(geometry, TransitionGeometry):
            raise ValueError(f"latent_ablation cuts a transition's latent; geometry {geometry.name!r} has none")
        self.latent_ablation = latent_ablation
        self._validate_components(visual_encoder, point_encoder, visual_codebook, geometric_codebook, transformer,
                                  visual_decoder, latent_dim)
        self.visual_encoder = visual_encoder
        self.point_encoder = point_encoder
        self.visual_codebook = visual_codebook
        self.geometric_codebook = geometric_codebook
        self.transformer = transformer
        self.num_views = num_views
        self.latent_dim = latent_dim
        self.figure_samples = figure_samples
        if visual_encoder is not None:
            self.visual_proj = nn.Linear(visual_encoder.out_dim, latent_dim)
            self.view_embed = nn.Parameter(torch.empty(num_views, latent_dim))
            nn.init.trunc_normal_(self.view_embed, std=0.02)
            if not isinstance(visual_decoder, nn.Module):
                visual_decoder = visual_decoder(feature_dim=visual_encoder.out_dim, num_views=num_views,
                                                dim=latent_dim)
        self.visual_decoder = visual_decoder
        # Targets of the visual branch: stop-gradient features of the goal. With a frozen encoder (DINOv2) those
        # come from the encoder itself. A trainable encoder regressing its own output can make its features
        # content-invariant (a collapse measured on ConvSmall: the image-dependent spread fell 100x in 100 steps),
        # so `visual_target_momentum` m makes the targets come from a copy updated as target <- m target +
        # (1 - m) online before every training step: m = 1 freezes the copy at initialisation, m < 1 is BYOL's EMA.
        self.visual_target_momentum = visual_target_momentum
        self.visual_target_encoder = None
        if visual_target_momentum is not None and visual_encoder is not None and \
                any(p.requires_grad for p in visual_encoder.parameters()):
            if not 0.0 <= visual_target_momentum <= 1.0:
                raise ValueError(f"visual_target_momentum must lie in [0, 1], got {visual_target_momentum}")
            self.visual_target_encoder = copy.deepcopy(visual_encoder).requires_grad_(False).eval()
        self._optimizer_factory = optimizer
        self._scheduler_factory = scheduler
        self.loss_weights = self._resolve_weights(loss_weights)

        names = []
        if self.has_visual:
            names += ["visual_pred", "visual_copy", "visual_shuffled"]
        if self.geometry.metric is not None:
            names += [f"{self.geometry.metric}_{k}" for k in ("pred", "copy", "shuffled")]
        self.diagnostics = nn.ModuleDict(
            {stage: nn.ModuleDict({n: MeanMetric() for n in names}) for stage in ("val", "test")}
        )
        self.save_hyperparameters({
            "geometry": self.geometry.name, "latent_dim": latent_dim, "num_views": num_views,
            "num_points": num_points, "num_keypoints": num_keypoints, "native_dim": native_dim,
            "num_embodiments": num_embodiments, "loss_weights": dict(self.loss_weights),
        })

    def train(self, mode: bool = True) -> LatentActionModule:
        super().train(mode)
        if self.visual_target_encoder is not None:  # the target copy never trains (and never drops out)
            self.visual_target_encoder.eval()
        return self

    # ------------------------------------------------------------------ construction checks
    @property
    def has_visual(self) -> bool:
        return self.visual_encoder is not None

    def _validate_components(self, visual_encoder, point_encoder, visual_codebook, geometric_codebook, transformer,
                             visual_decoder, latent_dim) -> None:
        g = self.geometry
        visual = [visual_encoder, visual_codebook, visual_decoder]
        if any(v is None for v in visual) and any(v is not None for v in visual):
            raise ValueError("visual_encoder, visual_codebook and visual_decoder come together (all or none)")
        if g.uses_point_encoder and point_encoder is None:
            raise ValueError(f"geometry {g.name!r} needs a point_encoder")
        if not g.uses_point_encoder and point_encoder is not None:
            raise ValueError(f"geometry {g.name!r} uses no point encoder; set point_encoder to null")
        if g.has_geometric_latent and geometric_codebook is None:
            raise ValueError(f"geometry {g.name!r} needs a geometric_codebook")
        if not g.has_geometric_latent and geometric_codebook is not None:
            raise ValueError(f"geometry {g.name!r} has no geometric latent; set geometric_codebook to null")
        g.check_components(visual=visual_encoder is not None, transformer=transformer, latent_dim=latent_dim)
        for name, cb in (("visual_codebook", visual_codebook), ("geometric_codebook", geometric_codebook)):
            if cb is not None and cb.dim != latent_dim:
                raise ValueError(f"{name}.dim {cb.dim} != latent_dim {latent_dim}")

    def _resolve_weights(self, loss_weights: Mapping[str, float] | None) -> dict[str, float]:
        given = dict(loss_weights or {})
        unknown = set(given) - set(DEFAULT_LOSS_WEIGHTS) - set(_EXTRA_WEIGHT_KEYS)
        if unknown:
            raise ValueError(f"unknown loss weight(s) {sorted(unknown)}; known: "
                             f"{sorted([*DEFAULT_LOSS_WEIGHTS, *_EXTRA_WEIGHT_KEYS])}")
        if "commitment" in given:
            for cb in (self.visual_codebook, self.geometric_codebook):
                if cb is not None and abs(cb.commitment - float(given["commitment"])) > 1e-12:
                    raise ValueError(f"loss_weights.commitment={given['commitment']} disagrees with a codebook's "
                                     f"commitment={cb.commitment} (the codebooks apply it)")
            given.pop("commitment")
        return {k: float(given.get(k, v)) for k, v in DEFAULT_LOSS_WEIGHTS.items()}

    # ------------------------------------------------------------------ batch handling
    def _batch_size(self, batch: Mapping[str, Any]) -> int:
        for key in ("image", "points", "keypoints", "native", "state"):
            if isinstance(batch.get(key), Tensor):
                return batch[key].shape[0]
        raise KeyError("batch holds none of image / points / keypoints / native / state (docs/design.md §3)")

    def _visual_features(self, batch: Mapping[str, Any]) -> tuple[Tensor, Tensor, Tensor]:
        """-> features (B, 2, V, P, F) (zeros for empty view slots), their stop-gradient targets (same shape; from
        the target encoder if there is one), view mask (B, V)."""
        if "image" not in batch or "image_mask" not in batch:
            raise KeyError("batch needs 'image' and 'image_mask' for the visual branch (docs/design.md §3)")
        img, vm = batch["image"], batch["image_mask"]
        if img.ndim != 6 or img.shape[1] != 2 or img.shape[3] != 3:
            raise ValueError(f"batch['image'] must be (B, 2, V, 3, H, W), got {tuple(img.shape)}")
        B, _, V = img.shape[:3]
        if V != self.num_views:
            raise ValueError(f"batch['image'] has {V} view slots but the model was built with num_views="
                             f"{self.num_views} (data.num_views)")
        if vm.shape != (B, V) or vm.dtype != torch.bool:
            raise ValueError(f"batch['image_mask'] must be ({B}, {V}) bool, got {vm.dtype} {tuple(vm.shape)}")
        flat = img.flatten(0, 2)  # (B * 2 * V, 3, H, W)
        sel = vm[:, None, :].expand(B, 2, V).reshape(-1).nonzero().squeeze(1)

        def run(encoder: nn.Module) -> Tensor:
            # Only images that exist go through the encoder (empty slots are common and DINOv2 is not cheap).
            chosen = sel if sel.numel() else sel.new_zeros(1)
            f = encoder(flat[chosen])  # (n, P, F)
            out = f.new_zeros(flat.shape[0], *f.shape[1:])
            out = out.index_copy(0, sel, f) if sel.numel() else out + 0.0 * f.sum()
            return out.reshape(B, 2, V, *f.shape[1:])

        feats = run(self.visual_encoder)
        if self.visual_target_encoder is None:
            return feats, feats.detach(), vm
        with torch.no_grad():
            return feats, run(self.visual_target_encoder), vm

    @torch.no_grad()
    def _update_visual_target(self) -> None:
        m = self.visual_target_momentum
        if self.visual_target_encoder is None or m == 1.0:
            return
        for t, o in zip(self.visual_target_encoder.parameters(), self.visual_encoder.parameters()):
            t.lerp_(o.detach(), 1.0 - m)

    def _context(self, feats: Tensor | None, view_mask: Tensor | None, frames: FrameSet | None):
        tok, msk, time, stream = [], [], [], []
        device = (feats if feats is not None else frames.tokens).device
        if feats is not None:
            _, _, V, P, _ = feats.shape
            x = self.visual_proj(feats) + self.view_embed[:, None]  # (M, 2, V, P, D)
            m = view_mask.repeat_interleave(P, dim=1)  # (M, V * P)
            for t in (0, 1):
                tok.append(x[:, t].flatten(1, 2))
                msk.append(m)
                time.append(torch.full((V * P,), t, device=device))
                stream.append(torch.zeros(V * P, dtype=torch.long, device=device))
        if frames is not None:
            _, _, H, T, _ = frames.tokens.shape
            for t in (0, 1):
                for h in range(H):
                    tok.append(frames.tokens[:, t, h])
                    msk.append(frames.key_mask[:, t, h])  # the hand's validity, and its token mask if any
                    time.append(torch.full((T,), t, device=device))
                    stream.append(torch.full((T,), 1 + self.geometry.hand_stream[h], device=device))
        return torch.cat(tok, 1), torch.cat(msk, 1), torch.cat(time), torch.cat(stream)

    def decoder_latent(self, quantized: Tensor, size: int) -> Tensor:
        """What a decoder receives for the codes ``quantized`` (n * size, ...): the codes themselves, or with
        ``latent_ablation`` zeros (``"zeros"``) or, within each block of ``size`` rows (one direction of the
        batch; a sample must not borrow its own time-reversed code), another sample's codes (``"shuffled"``)."""
        if self.latent_ablation is None:
            return quantized
        if self.latent_ablation == "zeros":
            return torch.zeros_like(quantized)
        blocks = quantized.shape[0] // size
        perm = torch.cat([random_derangement(size, quantized.device) + k * size for k in range(blocks)])
        return quantized[perm]

    def transition(self, batch: Mapping[str, Any], *, update: bool, backward: bool,
                   decode: bool = True) -> Transition:
        """The latent-action pass of a :class:`~.geometry_variants.TransitionGeometry`: visual and geometric tokens of
        both frames through the transformer, quantised, and (``decode``) decoded into the other frame; ``backward``
        batches the time-reversed pair behind the forward one."""
        B = self._batch_size(batch)
        feats = targets = view_mask = frames = None
        if self.has_visual:
            feats, targets, view_mask = self._visual_features(batch)
        S = self.geometry.num_streams
        if S:
            frames = self.geometry.frames(batch, self.point_encoder)
        if backward:  # the time-reversed pair through the same weights, batched with the forward one
            if feats is not None:
                feats, targets = torch.cat([feats, feats.flip(1)]), torch.cat([targets, targets.flip(1)])
                view_mask = torch.cat([view_mask, view_mask])
            if frames is not None:
                frames = frames.cat(frames.flip())
        tokens, mask, time, stream = self._context(feats, view_mask, frames)
        v_lat, g_lat = self.transformer(tokens, mask, time, stream, visual=feats is not None,
                                        num_geometric_streams=S)
        vis = geo = None
        src = tgt = copy_src = None
        if feats is not None:
            valid = view_mask.any(dim=1)
            lmask = valid[:, None].expand(-1, v_lat.shape[1])
            vq = self.visual_codebook(v_lat, lmask, update=update, reduction="none")
            src, tgt, copy_src = feats[:, 0], targets[:, 1], targets[:, 0]  # targets: stop-gradient (docs/design.md §8)
            pred = err = None
            if decode:
                pred = self.visual_decoder(src, view_mask, self.decoder_latent(vq.quantized, B))
                err = self.visual_decoder.error(pred.float(), tgt.float(), view_mask)
            vis = LatentBranch(vq, valid, lmask, pred, err, view_mask)
        if S:
            valid = self.geometry.stream_mask(frames)
            lmask = valid[..., None].expand(-1, -1, g_lat.shape[2])
            vq = self.geometric_codebook(g_lat, lmask, update=update, reduction="none")
            pred = err = None
            if decode:
                pred = self.geometry.decode(frames, self.decoder_latent(vq.quantized, B))
                err = self.geometry.error(pred, frames)
            geo = LatentBranch(vq, valid, lmask, pred, err, frames.pair_mask)
        return Transition(B, 2 if backward else 1, vis, geo, src, tgt, copy_src, view_mask, frames)

    # ------------------------------------------------------------------ steps
    def _check_finite(self, total: Tensor, terms: Mapping[str, Tensor]) -> None:
        named = {**terms, "loss": total}
        values = torch.stack([v.detach().float() for v in named.values()])
        if not bool(torch.isfinite(values).all()):  # one device sync per step
            bad = {k: float(v.detach()) for k, v in named.items() if not torch.isfinite(v.detach()).all()}
            raise FloatingPointError(
                f"non-finite loss term(s) {sorted(bad)} ({bad}) at global step {self.global_step}; "
                "stopping before the optimizer step"
            )

    def _step(self, batch: Mapping[str, Any], stage: str) -> Tensor:
        train = stage == "train"
        B = self._batch_size(batch)
        if train:
            self._update_visual_target()
        out = self.geometry.run(self, batch, update=train, backward=self.loss_weights["backward"] != 0.0)
        total, terms, stats = self.geometry.losses(self, out)
        if train:
            self._check_finite(total, terms)
        kw = {"on_step": train, "on_epoch": not train, "batch_size": B, "sync_dist": not train}
        self.log(f"{stage}/loss", total, prog_bar=True, **kw)
        self.log_dict({f"{stage}/{k}": v for k, v in terms.items()}, **kw)
        self.log_dict({f"{stage}/codebook/{cb}/{k}": v.float() for cb, s in stats.items() for k, v in s.items()
                       if k != "restarted" or train}, **kw)
        if not train:
            perm = shuffle_permutation(_diagnostic_groups(batch), B)
            diag = self.geometry.diagnostics(self, out, perm)
            metrics = self.diagnostics[stage]
            for name, (values, mask) in diag.items():
                if bool(mask.any()):
                    metrics[name].update(values[mask].float())
                    self.log(f"{stage}/{name}", metrics[name], on_step=False, on_epoch=True)
        return total

    # ------------------------------------------------------------------ checkpoints
    def _quantizers(self) -> dict[str, VectorQuantizer]:
        return {name: m for name, m in self.named_modules() if isinstance(m, VectorQuantizer)}

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """The codebooks' restart generators (not in the state_dict, which the zoo loads strictly): with them a
        resumed run draws the same replacement codes as an uninterrupted one."""
        checkpoint["codebook_rng"] = {name: q.rng_state() for name, q in self._quantizers().items()}

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        states = checkpoint.get("codebook_rng")
        if states is None:  # a checkpoint from before: the generators seed themselves at their next draw
            return
        quantizers = self._quantizers()
        if set(states) != set(quantizers):
            raise KeyError(f"checkpoint's codebook_rng names {sorted(states)}, the model has {sorted(quantizers)}")
        for name, state in states.items():
            quantizers[name].set_rng_state(state)

    # ------------------------------------------------------------------ Lightning hooks
    def training_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        return self._step(batch, "train")

    def validation_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        return self._step(batch, "val")

    def test_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        return self._step(batch, "test")

    def configure_optimizers(self):
        if self._optimizer_factory is None:
            raise ValueError("no optimizer configured (model.optimizer, e.g. ${stage.optimizer})")
        params = [p for p in self.parameters() if p.requires_grad]  # frozen DINOv2 stays out
        optimizer = self._optimizer_factory(params)
        if self._scheduler_factory is None:
            return optimizer
        return {"optimizer": optimizer,
                "lr_scheduler": {"scheduler": self._scheduler_factory(optimizer), "interval": "step"}}

    # ------------------------------------------------------------------ public API (probe, stage 2)
    def latent_spec(self) -> dict[str, tuple[int, ...]]:
        """Shape (without the batch axis) of every embedding :meth:`encode` returns."""
        return self.geometry.latent_spec(self)

    @torch.no_grad()
    def encode(self, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """Post-quantisation embeddings (float32, also under autocast) of the forward transition (start -> goal);
        codebooks are not updated.

        Returns (Q = 4, D = 128; invalid streams are zeros with index -1 and mask False):

        - ``visual`` (B, Q, D), ``visual_indices`` (B, Q), ``visual_mask`` (B,) — if the model has a visual branch;
        - ``points_shared``: ``geometric`` (B, Q, D), ``geometric_indices`` (B, Q), ``geometric_mask`` (B,);
        - ``hand_motion`` / ``native``: ``left``, ``right`` (B, Q, D) each (+ ``left_indices``, ``right_indices``,
          ``left_mask``, ``right_mask``), and stacked ``geometric`` (B, 2, Q, D), ``geometric_indices`` (B, 2, Q),
          ``geometric_mask`` (B, 2);
        - ``opfa``: ``geometric`` (B, 2, 2, 1024) = (start|goal, left|right, 8 x 128 flattened),
          ``geometric_indices`` (B, 2, 2, 8), ``geometric_mask`` (B, 2, 2).
        """
        return self.geometry.embeddings(self, batch)

    @torch.no_grad()
    def tokenize(self, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """Code indices for stage 2: ``visual`` (B, Q) and ``geometric`` (shape as in :meth:`encode`); -1 = none."""
        enc = self.encode(batch)
        return {k[: -len("_indices")]: v for k, v in enc.items()
                if k.endswith("_indices") and k.split("_")[0] in ("visual", "geometric")}

    @torch.no_grad()
    def reconstruction_figure(self, batch: Mapping[str, Any], num_samples: int | None = None, *,
                              embodiment_names: Sequence[str] | None = None,
                              source_names: Sequence[str] | None = None):
        """A matplotlib Figure: per sample (rows, one per source of the batch first) and hand, the start, goal and
        predicted goal in panels that share their limits (:mod:`~.figure`); a hand without a valid pair is a
        labelled empty panel.

        ``embodiment_names`` / ``source_names`` name the batch's ``embodiment`` / ``dataset`` ids (the data config's
        vocabularies: the model has only the ids). Point variants draw 3D clouds (OPFA: its reconstruction of the
        goal cloud from the goal's codes); METIS draws keypoints; Native Kinematics plots the joint vectors;
        ``none`` says it has no geometric stream.
        """
        from matplotlib.figure import Figure

        from gala_exp.models.latent_action.figure import draw_reconstruction, figure_rows, row_label

        B = self._batch_size(batch)
        rows = figure_rows(batch, num_samples or self.figure_samples, B)
        index = torch.tensor(rows, dtype=torch.long)

        def pick(v):
            if isinstance(v, Tensor) and v.ndim > 0 and v.shape[0] == B:
                return v[index.to(v.device)]
            return [v[i] for i in rows] if isinstance(v, (list, tuple)) and len(v) == B else v

        sub = {k: pick(v) for k, v in batch.items()}
        g = self.geometry
        data = g.figure_data(self, sub)
        if data is None:
            fig = Figure(figsize=(4, 2))
            fig.text(0.5, 0.5, f"geometry {g.name!r}: no geometric stream to draw", ha="center", va="center")
            return fig
        labels = [row_label(sub, i, embodiment_names=embodiment_names, source_names=source_names)
                  for i in range(len(rows))]
        return draw_reconstruction(data, plot=g.plot, metric=g.metric, rows=labels)
