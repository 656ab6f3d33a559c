"""Stage-2 co-training (App. E-b, Table VII; docs/design.md §10): the LightningModule around :class:`~.model.GalaVLA`.

Batch contract of stage 2 (B = batch; the data side builds it, any input may also come pre-processed)::

    image           (B, H, W, 3) uint8          one camera image per sample (224 x 224 -> 64 merged tokens), or
    pixel_values    (ΣP, 1176) float32          + image_grid_thw (B, 3) int64: already processed (Qwen2-VL patches)
    language        list[str] (B)               the instruction, or
    input_ids       (B, L) int64                + attention_mask (B, L): the full prompt, left-padded, with the
                                                <|image_pad|> run expanded and the N bridge tokens last
    state           (B, 128) float32            + state_mask (B, 128) bool: proprioception, padded (masked = 0)
    action          (B, 16, 128) float32        + action_mask (B, 16, 128) bool: the normalised chunk, padded
    has_action      (B,) bool                   False: the sample adds the bridge loss only
    embodiment_id   (B,) int64                  the action head's per-embodiment slot (< 32; GR1: 24)
    code_targets    (B, N) int64                stage-1 code indices, -1 absent; or
    stage1          a stage-1 batch (docs/design.md §3) of the same samples: the frozen stage-1 tokenizer computes them

Loss = ``loss_weights.action`` · L_action + ``loss_weights.bridge`` · L_bridge (Table VII: 1.0 and 0.1),
halved with ``halve_loss`` (the released code divides the sum by 2; *reading*: off by default, Table VII gives
the weights only). Trainable (Table VII): the LLM, the multimodal projector (the vision merger; ``tune_projector``,
Table VII "Yes" — the released code freezes the whole vision tower, merger included), the action model, the
image-type embedding, the bridge embedding rows and the bridge heads; frozen: the vision blocks and the stage-1
tokenizer. The embedding matrix goes to a no-weight-decay group when only the bridge rows train (AdamW's decay
would otherwise move the frozen rows), and its gradient outside the bridge rows is zeroed right before each
optimiser step (:meth:`VLAModule.on_before_optimizer_step`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import pytorch_lightning as pl
import torch
from torch import Tensor, nn

from gala_exp.models.vla.action_head import FlowMatchingActionHead
from gala_exp.models.vla.backbone import QwenVLBackbone
from gala_exp.models.vla.bridge import (BridgeSpec, BridgeTargets, CodeHistogram, add_bridge_tokens,
                                       bridge_token_names)
from gala_exp.models.vla.model import GalaVLA
from gala_exp.models.vla.tokenizer import chat_prompts, encode_prompts, special_token_ids, tiny_tokenizer

__all__ = ["DEFAULT_LOSS_WEIGHTS", "VLAModule"]

log = logging.getLogger(__name__)

#: Table VII: action 1.0, bridge 0.1.
DEFAULT_LOSS_WEIGHTS = {"action": 1.0, "bridge": 0.1}


def _sharded_view_offset(root: nn.Module, param: nn.Parameter) -> int:
    """Where FSDP's (``use_orig_params=True``, Lightning's default) sharded 1-D view of ``param`` starts in the
    flattened parameter: its flat parameter's ``_shard_param_infos`` (torch's FSDP internals). Not exercised
    without an accelerator: CPU tests cover the full-gradient path and the flat-slice arithmetic."""
    from torch.distributed.fsdp import FullyShardedDataParallel

    for m in root.modules():
        if isinstance(m, FullyShardedDataParallel):
            flat = getattr(getattr(m, "_handle", None), "flat_param", None)
            for p, info in zip(getattr(flat, "_params", None) or (), getattr(flat, "_shard_param_infos", ())):
                if p is param:
                    return int(info.intra_param_start_idx or 0)
    raise ValueError("the embedding's gradient is not the full matrix and no FSDP flat parameter holds it; cannot "
                     "mask the frozen embedding rows (use_orig_params=True is needed)")


class VLAModule(pl.LightningModule):
    """GALA's stage-2 VLA (module docstring).

    Args:
        backbone: ``(token_ids=...) -> QwenVLBackbone`` (a Hydra ``_partial_`` node), or a built backbone.
        action_head: ``(backbone_embedding_dim=...) -> FlowMatchingActionHead`` (``_partial_``), or a built head.
        tokenizer: the text tokenizer (``load_tokenizer``); None: the tiny BPE.
        stage1: the frozen stage-1 tokenizer (a LatentActionModule, e.g. the ``gala.mini`` zoo entry); None when
            the batches carry ``code_targets`` and ``bridge_streams`` says what they are.
        visual_stage1: the model giving the visual codes when ``stage1`` has no visual latent (OPFA: GALA w/o PC).
        bridge_streams: expected streams ``[{name, num_tokens, codebook_size[, codebook]}]``: checked against the
            stage-1 tokenizer's (a mismatch is an error), or the spec itself without one.
        bridge_head: ``per_codebook`` | ``single``; single_codebook_size: the single head's K (released: 128).
        loss_weights: ``action``, ``bridge``; halve_loss: divide the weighted sum by 2 (the released code).
        tune_all_llm_embedding: train every embedding row (default: only the bridge rows).
        optimizer: ``params -> Optimizer`` (``_partial_`` AdamW); scheduler: optional ``optimizer -> LRScheduler``.
        metadata: normalisation statistics per embodiment (saved with :meth:`save_pretrained`).
        denoised_validation: also run the full inference on validation batches (module docstring of
            :meth:`_denoised_metrics`: ``val/denoised_action_mse`` beside its baselines).
        denoised_validation_every: run it only at validations whose global step is a multiple of this (App. E-b:
            10,000, with standard validation every 200); None: at every validation. With a second validation
            loader (the datamodule's denoised split, dataloader_idx 1) the inference runs on that loader only.
        code_cache: a directory for the stage-1 codes per pair, keyed by the tokenizer's digest
            (:mod:`~.code_cache`); None computes them for every batch.
        prefill_cache: with a code cache, compute every training pair's codes before the first step
            (:meth:`prefill_code_cache`); False fills the cache as batches come.
        latent_actions: False builds the VLA without latent actions (``model/tokenizer=none``, App. C's baseline
            every latent-action method must beat): the same model, data and recipe with no bridge tokens, no
            bridge heads and no bridge loss; no stage-1 tokenizer may be given, and the datamodule builds no
            stage-1 view.
    """

    def __init__(self, backbone: QwenVLBackbone | Callable[..., QwenVLBackbone],
                 action_head: FlowMatchingActionHead | Callable[..., FlowMatchingActionHead], *, tokenizer=None,
                 stage1: nn.Module | None = None, visual_stage1: nn.Module | None = None,
                 bridge_streams: Sequence[Mapping[str, Any]] | None = None, bridge_head: str = "per_codebook",
                 single_codebook_size: int = 128, loss_weights: Mapping[str, float] | None = None,
                 halve_loss: bool = False, tune_all_llm_embedding: bool = False,
                 optimizer: Callable[..., torch.optim.Optimizer] | None = None,
                 scheduler: Callable[[torch.optim.Optimizer], Any] | None = None,
                 metadata: Mapping[str, Any] | None = None, denoised_validation: bool = True,
                 denoised_validation_every: int | None = None, code_cache: str | None = None,
                 prefill_cache: bool = True, latent_actions: bool = True) -> None:
        super().__init__()
        self.denoised_validation = bool(denoised_validation)
        if denoised_validation_every is not None and int(denoised_validation_every) < 1:
            raise ValueError(f"denoised_validation_every must be >= 1 or None, got {denoised_validation_every!r}")
        self.denoised_validation_every = None if denoised_validation_every is None else int(denoised_validation_every)
        self._val_code_hist: CodeHistogram | None = None
        self.tokenizer = tokenizer if tokenizer is not None else tiny_tokenizer()
        self.latent_actions = bool(latent_actions)
        if not self.latent_actions:
            given = [k for k, v in (("model.stage1", stage1 is not None),
                                    ("model.visual_stage1", visual_stage1 is not None),
                                    ("model.bridge_streams", bool(bridge_streams))) if v]
            if given:
                raise ValueError(f"latent_actions=false (the VLA without latent actions) takes no bridge, but "
                                 f"{', '.join(given)} is set; use model/tokenizer=none")
            stage1 = visual_stage1 = None
        self.bridge_targets = BridgeTargets(stage1, visual_stage1) if stage1 is not None else None
        expected = BridgeSpec.from_list(bridge_streams) if bridge_streams else None
        if not self.latent_actions:
            spec = BridgeSpec(())
        elif self.bridge_targets is not None:
            spec = self.bridge_targets.spec
            if expected is not None:
                spec.check_matches(expected, what="model.bridge_streams")
        elif expected is not None:
            spec = expected
        else:
            raise ValueError("the bridge needs a stage-1 tokenizer (model.stage1) or its streams "
                             "(model.bridge_streams); the VLA without latent actions is model/tokenizer=none")
        self.code_cache = None
        self.prefill_cache = bool(prefill_cache)
        if code_cache is not None and self.bridge_targets is not None:
            from gala_exp.models.vla.code_cache import CodeCache, tokenizer_digest

            self.code_cache = CodeCache(tokenizer_digest(self.bridge_targets.models), spec.num_tokens, code_cache)
        rows = add_bridge_tokens(self.tokenizer, spec.num_tokens) if spec.num_tokens else None
        self.bridge_suffix = "".join(bridge_token_names(spec.num_tokens))
        if not isinstance(backbone, nn.Module):
            backbone = backbone(token_ids=special_token_ids(self.tokenizer))
        if not isinstance(action_head, nn.Module):
            action_head = action_head(backbone_embedding_dim=backbone.hidden_size)
        self.model = GalaVLA(backbone, action_head, spec, bridge_rows=rows, bridge_head=bridge_head,
                             single_codebook_size=single_codebook_size,
                             tune_all_llm_embedding=tune_all_llm_embedding, metadata=metadata)
        weights = {**DEFAULT_LOSS_WEIGHTS, **dict(loss_weights or {})}
        unknown = set(weights) - set(DEFAULT_LOSS_WEIGHTS)
        if unknown:
            raise ValueError(f"unknown stage-2 loss weight(s) {sorted(unknown)}; known: {sorted(DEFAULT_LOSS_WEIGHTS)}")
        if not self.latent_actions:  # no bridge term at all; recorded as weight 0 in the hyperparameters
            weights["bridge"] = 0.0
        self.loss_weights, self.halve_loss = weights, halve_loss
        self._optimizer_factory, self._scheduler_factory = optimizer, scheduler
        self.save_hyperparameters({"bridge_streams": spec.to_list(), "bridge_head": bridge_head,
                                   "loss_weights": weights, "halve_loss": halve_loss,
                                   "tune_all_llm_embedding": tune_all_llm_embedding,
                                   "latent_actions": self.latent_actions})

    @property
    def spec(self) -> BridgeSpec:
        return self.model.bridge

    # ------------------------------------------------------------------ inputs
    def backbone_inputs(self, batch: Mapping[str, Any]) -> dict[str, Tensor]:
        """``input_ids``, ``attention_mask``, ``pixel_values``, ``image_grid_thw`` on the module's device, built
        from ``image`` / ``language`` where the batch does not carry them (batch contract)."""
        bb = self.model.backbone
        if "pixel_values" in batch:
            if "image_grid_thw" not in batch:
                raise KeyError("batch['pixel_values'] needs batch['image_grid_thw']")
            pixel_values, grid = batch["pixel_values"], batch["image_grid_thw"]
        elif "image" in batch:
            pixel_values, grid = bb.process_images(batch["image"])
        else:
            raise KeyError("a stage-2 batch needs 'image' (B, H, W, 3) uint8 or 'pixel_values' + 'image_grid_thw'")
        if "input_ids" in batch:
            if "attention_mask" not in batch:
                raise KeyError("batch['input_ids'] needs batch['attention_mask']")
            ids, mask = batch["input_ids"], batch["attention_mask"]
        elif "language" in batch:
            prompts = chat_prompts(self.tokenizer, list(batch["language"]), bb.num_image_tokens(grid),
                                   suffix=self.bridge_suffix)
            ids, mask = encode_prompts(self.tokenizer, prompts)
        else:
            raise KeyError("a stage-2 batch needs 'language' (list[str]) or 'input_ids' + 'attention_mask'")
        d = self.device
        return {"input_ids": ids.to(d), "attention_mask": mask.to(d), "pixel_values": pixel_values.to(d),
                "image_grid_thw": grid.to(d)}

    def no_codes(self, batch: Mapping[str, Any]) -> Tensor:
        """(B, 0) int64: the codes of a VLA without latent actions, for any batch with ``dataset`` (the datamodule's
        ``code_lookup``: it then builds no stage-1 view)."""
        ids = batch["dataset"]
        return torch.zeros(ids.shape[0], 0, dtype=torch.long, device=ids.device)

    def attach_code_lookup(self, dm: Any, *, cache: bool = True) -> str | None:
        """Hand ``dm`` (a stage-2 datamodule: ``code_lookup``) what lets it skip the stage-1 view: :meth:`no_codes`
        for a VLA without latent actions, else (``cache``) the code cache's lookup. -> ``"none"``, ``"cache"``, or
        None when nothing was attached (no such datamodule, or codes computed per batch)."""
        if dm is None or not hasattr(dm, "code_lookup"):
            return None
        if self.spec.num_tokens == 0:
            dm.code_lookup = self.no_codes  # no latent actions: no batch needs a stage-1 view
            return "none"
        if cache and self.code_cache is not None:
            dm.code_lookup = self.code_cache.lookup  # cached pairs: the datamodule skips their stage-1 view
            return "cache"
        return None

    def code_targets(self, batch: Mapping[str, Any]) -> Tensor:
        """(B, N) int64: the batch's ``code_targets``, or the frozen stage-1 tokenizer's on ``batch['stage1']``
        ((B, 0) without latent actions)."""
        if self.spec.num_tokens == 0:
            B = batch["state"].shape[0]
            return torch.zeros(B, 0, dtype=torch.long, device=self.device)
        if "code_targets" in batch:
            return batch["code_targets"].to(self.device)
        if self.bridge_targets is None or "stage1" not in batch:
            raise KeyError("a stage-2 batch needs 'code_targets' (B, N) or 'stage1' (a stage-1 batch) with a "
                           "stage-1 tokenizer (model.stage1)")
        targets = self.bridge_targets.to(self.device)
        if self.code_cache is not None:
            return self.code_cache(batch["stage1"], targets)
        return targets(batch["stage1"])

    # ------------------------------------------------------------------ steps
    def losses(self, batch: Mapping[str, Any], **kw: Any) -> dict[str, Tensor]:
        """The loss terms and their weighted ``loss`` (module docstring); ``kw`` (``noise``, ``t``) for tests."""
        for key in ("state", "action", "action_mask", "embodiment_id"):
            if key not in batch:
                raise KeyError(f"a stage-2 batch needs {key!r} (VLAModule docstring)")
        B = batch["state"].shape[0]
        has_action = batch.get("has_action")
        terms = self.model.losses(
            self.backbone_inputs(batch), state=batch["state"], state_mask=batch.get("state_mask"),
            action=batch["action"], action_mask=batch["action_mask"], embodiment_id=batch["embodiment_id"],
            code_targets=self.code_targets(batch),
            has_action=has_action if has_action is not None else torch.ones(B, dtype=torch.bool,
                                                                            device=batch["state"].device), **kw)
        total = self.loss_weights["action"] * terms["action"] + self.loss_weights["bridge"] * terms["bridge"]
        terms["loss"] = total / 2 if self.halve_loss else total
        return terms

    def _step(self, batch: Mapping[str, Any], stage: str) -> Tensor:
        terms = self.losses(batch)
        B = batch["state"].shape[0]
        train = stage == "train"
        if train and not bool(torch.isfinite(terms["loss"].detach())):
            raise FloatingPointError(f"non-finite stage-2 loss at global step {self.global_step}: "
                                     f"action {float(terms['action'])}, bridge {float(terms['bridge'])}")
        kw = {"on_step": train, "on_epoch": not train, "batch_size": B, "sync_dist": not train,
              "add_dataloader_idx": False}  # the denoised split's loader logs other keys
        self.log(f"{stage}/loss", terms["loss"], prog_bar=True, **kw)
        self.log_dict({f"{stage}/{k}": v.float() for k, v in terms.items() if k != "loss"}, **kw)
        return terms["loss"]

    def training_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        return self._step(batch, "train")

    def denoised_due(self) -> bool:
        """Whether this validation runs the full inference (``denoised_validation_every``; never in the sanity
        check when a cadence is set)."""
        if not self.denoised_validation:
            return False
        every = self.denoised_validation_every
        if every is None:
            return True
        trainer = self._trainer
        if trainer is None:
            return True
        step = int(trainer.global_step)
        return not trainer.sanity_checking and step > 0 and step % every == 0

    def _separate_denoised_split(self) -> bool:
        trainer = self._trainer
        return trainer is not None and len(trainer.num_val_batches) > 1  # one entry per validation loader

    def validation_step(self, batch: Mapping[str, Any], batch_idx: int, dataloader_idx: int = 0) -> Tensor | None:
        """Loader 0 (the 1% split): the losses, bridge accuracy and its baselines; the denoised action error too
        when there is no separate denoised split and it is due. Loader 1 (the 0.1% denoised split): the denoised
        action error only, when due (:meth:`denoised_due`); other validations skip its batches."""
        if dataloader_idx == 1:
            if self.denoised_due():
                self._denoised_metrics(batch, batch_idx, bridge_baselines=False)
            return None
        if self.denoised_validation and "code_targets" not in batch:  # the frozen tokenizer runs once per batch
            batch = {**batch, "code_targets": self.code_targets(batch)}
        loss = self._step(batch, "val")
        if self.denoised_validation:
            inference = self.denoised_due() and not self._separate_denoised_split()
            self._denoised_metrics(batch, batch_idx, inference=inference)
        return loss

    @torch.no_grad()
    def _denoised_metrics(self, batch: Mapping[str, Any], batch_idx: int, *, inference: bool = True,
                          bridge_baselines: bool = True) -> None:
        """The full inference (``num_steps`` Euler steps from seeded noise) against the ground-truth chunk, in the
        normalised action space, with its baselines: the training mean action (0 there) and, where the batch has
        it, the copy-the-current-state chunk (``copy_action``). Also the bridge's majority-code baseline (per
        token position, accumulated over the epoch, reported at its end beside ``val/bridge_accuracy``)."""
        B = batch["state"].shape[0]
        has = batch.get("has_action", torch.ones(B, dtype=torch.bool, device=batch["state"].device))
        m = batch["action_mask"].bool() & has[:, None, None]
        n = m.sum()
        if inference and int(n) > 0:
            g = torch.Generator(device=self.device).manual_seed(10_000 + batch_idx)  # same noise every epoch
            pred = self.predict_action(batch, generator=g).to(batch["action"].dtype)
            target = batch["action"]

            def mse(x: Tensor) -> Tensor:
                return torch.where(m, (x - target) ** 2, 0.0).sum() / n

            kw = {"on_step": False, "on_epoch": True, "batch_size": int(n), "sync_dist": True,
                  "add_dataloader_idx": False}
            self.log("val/denoised_action_mse", mse(pred), prog_bar=True, **kw)
            self.log("val/baseline_mean_action_mse", mse(torch.zeros_like(target)), **kw)
            if "copy_action" in batch:
                self.log("val/baseline_copy_state_mse", mse(batch["copy_action"].to(target.dtype)), **kw)
        if not bridge_baselines or self.spec.num_tokens == 0:
            return
        if self._val_code_hist is None:
            self._val_code_hist = CodeHistogram(self.spec)
        self._val_code_hist.update(self.code_targets(batch))

    def on_validation_epoch_start(self) -> None:
        self._val_code_hist = None

    def on_validation_epoch_end(self) -> None:
        hist = self._val_code_hist
        if hist is None or hist.total == 0:
            return
        self.log("val/bridge_majority_accuracy", torch.tensor(hist.majority_accuracy()), sync_dist=True)
        self.log("val/bridge_chance_accuracy", torch.tensor(hist.chance_accuracy()), sync_dist=True)

    def test_step(self, batch: Mapping[str, Any], batch_idx: int) -> Tensor:
        return self._step(batch, "test")

    @torch.no_grad()
    def predict_action(self, batch: Mapping[str, Any], *, noise: Tensor | None = None,
                       generator: torch.Generator | None = None, num_steps: int | None = None) -> Tensor:
        """(B, 16, 128) normalised actions for a batch without actions (image, language, state, embodiment_id)."""
        return self.model.get_action(self.backbone_inputs(batch), state=batch["state"].to(self.device),
                                     state_mask=batch.get("state_mask"), embodiment_id=batch["embodiment_id"],
                                     noise=noise, generator=generator, num_steps=num_steps)

    # ------------------------------------------------------------------ optimisation
    def param_groups(self) -> list[dict[str, Any]]:
        """Trainable parameters; the embedding matrix alone without weight decay when only its bridge rows train
        (its other rows have zero gradients, and AdamW's decoupled decay would still shrink them)."""
        emb = self.model.embedding_weight
        params = [p for p in self.parameters() if p.requires_grad]
        if self.model.tune_all_llm_embedding or not emb.requires_grad:
            return [{"params": params}]
        rest = [p for p in params if p is not emb]
        return [{"params": rest}, {"params": [emb], "weight_decay": 0.0}]

    def on_before_optimizer_step(self, optimizer) -> None:
        """Only the bridge rows of the embedding train: their gradient is masked here, after backward (and DDP's
        all-reduce, or FSDP's reduce-scatter) and before gradient clipping and the step, on the tensor the
        optimiser reads, so it holds for every strategy (docs/design.md §10)."""
        emb = self.model.embedding_weight
        grad = emb.grad
        if grad is None or self.model.bridge_rows is None or self.model.tune_all_llm_embedding:
            return
        full = (self.model.backbone.vocab_rows, self.model.backbone.hidden_size)
        offset = 0 if tuple(grad.shape) == full else _sharded_view_offset(self.trainer.strategy.model, emb)
        self.model.mask_frozen_embedding_grad(offset)

    def configure_optimizers(self):
        if self._optimizer_factory is None:
            raise ValueError("no optimizer configured (model.optimizer)")
        optimizer = self._optimizer_factory(self.param_groups())
        if self._scheduler_factory is None:
            return optimizer
        return {"optimizer": optimizer,
                "lr_scheduler": {"scheduler": self._scheduler_factory(optimizer), "interval": "step"}}

    def on_fit_start(self) -> None:
        """Refuse bf16-stored trainable weights under a mixed precision
        (:func:`~gala_exp.models.precision.check_fp32_masters`). Take the data's normalisation statistics (a stage-2
        datamodule's ``stage2_metadata``) into the model's metadata, so checkpoints and ``save_pretrained`` carry
        what turns outputs back into joint targets; hand the code cache's lookup to the datamodule."""
        from gala_exp.models.precision import check_fp32_masters

        check_fp32_masters(self, getattr(self.trainer, "precision", None))
        dm = getattr(self.trainer, "datamodule", None)
        meta = getattr(dm, "stage2_metadata", None)
        if callable(meta):
            self.model.metadata = {**dict(self.model.metadata or {}), **meta()}
        if self.attach_code_lookup(dm) == "cache" and self.prefill_cache and hasattr(dm, "pair_dataloader"):
            self.prefill_code_cache(dm)

    @torch.no_grad()
    def prefill_code_cache(self, dm, split: str = "train", progress: bool = True) -> int:
        """Compute the codes of every ``split`` pair not yet in the code cache, in one pass before training, and
        save the cache; -> pairs computed. Training draws pairs with replacement, so a cache filled on the way
        serves a whole batch only late (after 3 passes ~96% of the pairs are cached, and ~27% of 32-pair batches):
        without this pass most steps still build the stage-1 view."""
        if self.code_cache is None:
            raise ValueError("prefill_code_cache needs model.code_cache (a directory)")
        targets = self.bridge_targets.to(self.device)
        loader = dm.pair_dataloader(split)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(loader), desc="stage-1 codes", unit="batch", leave=False)
        before = self.code_cache.misses
        for raw in loader:
            if self.code_cache.lookup(raw) is None:
                raw = {k: v.to(self.device) if isinstance(v, Tensor) else v for k, v in raw.items()}
                self.code_cache(dm.make_geometry(raw, train=True)["stage1"], targets)
            if bar is not None:
                bar.update()
        if bar is not None:
            bar.close()
        path = self.code_cache.save()
        done = self.code_cache.misses - before
        log.info("stage-1 code cache: %d pairs computed before training, %d in all%s", done, len(self.code_cache),
                 f" ({path})" if path else "")
        return done

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """The normalisation statistics ride along in Lightning checkpoints too (they are no tensors); the code
        cache is written beside them."""
        checkpoint["vla_metadata"] = self.model.metadata
        if self.code_cache is not None:
            self.code_cache.save()

    def on_fit_end(self) -> None:
        if self.code_cache is not None:
            path = self.code_cache.save()
            c = self.code_cache
            log.info("stage-1 code cache: %d pairs (%d looked up, %d computed)%s", len(c), c.hits, c.misses,
                     f", {path}" if path else "")

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        self.model.metadata = dict(checkpoint.get("vla_metadata", {}))

    # ------------------------------------------------------------------ released layout
    def save_pretrained(self, directory, **kw: Any):
        """:meth:`GalaVLA.save_pretrained` plus the tokenizer files (bridge tokens included)."""
        root = self.model.save_pretrained(directory, **kw)
        self.tokenizer.save_pretrained(str(root))
        return root

    @classmethod
    def from_pretrained(cls, directory, *, device: str | torch.device = "cpu") -> VLAModule:
        """A module around :meth:`GalaVLA.load_pretrained` (weights strict, the directory's metadata) with the
        directory's own tokenizer (its bridge tokens included), for inference: no stage-1 tokenizer is attached,
        so the bridge streams come from the checkpoint's ``bridge_cfg``."""
        from gala_exp.models.vla.tokenizer import load_tokenizer

        model = GalaVLA.load_pretrained(directory)
        tokenizer = load_tokenizer(directory, pretrained=True)
        module = cls(model.backbone, model.action_head, tokenizer=tokenizer, bridge_streams=model.bridge.to_list(),
                     latent_actions=model.bridge.num_tokens > 0, bridge_head=model.bridge_head,
                     single_codebook_size=model.single_codebook_size,
                     tune_all_llm_embedding=model.tune_all_llm_embedding, metadata=model.metadata)
        module.model.load_state_strict(model.state_dict(), source=f"checkpoint {directory}")
        return module.to(device).eval()

    def trainable_parameter_names(self) -> list[str]:
        return [n for n, p in self.named_parameters() if p.requires_grad]
