"""The reconstruction evaluator (``evaluator=recon``): a stage-1 model's own validation pass, as numbers.

::

    model (frozen, eval) + cfg.data ──► Lightning validate ──► LatentActionModule.validation_step on every batch
        ──► epoch means of what it logs under ``val/``, the prefix dropped:
            {chamfer | keypoints | native}_{pred, copy, shuffled}   geometric decoder error: own codes, copy the
            visual_{pred, copy, shuffled}                            start, another sample's codes (cyclic shift)
            loss, forward/*, backward/*                              the training objective's terms
            codebook/{visual, geometric}/{perplexity, used_codes, dead_codes}

Nothing is re-derived here: the module defines its diagnostics (docs/design.md §8) and this evaluator only runs them
over a whole split, so a number in a zoo card means what the training logs mean. A latent that carries the sample's
motion shows ``*_pred < *_copy`` and ``*_pred < *_shuffled``; ``*_pred ≈ *_shuffled`` is collapse.

Reproducible: validation batches come in a fixed order (``SequentialPairSampler``), the on-device draws from the
data config's seeded generator, and the global RNGs are seeded with ``seed`` just before the pass, so publishing
(after training) and re-evaluating a zoo entry (fresh process) measure the same thing.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch

log = logging.getLogger(__name__)

__all__ = ["ReconEvaluator"]

SPLITS = ("val", "test")


class ReconEvaluator:
    """Stage-1 reconstruction and collapse diagnostics over a split (module docstring).

    Args:
        split: ``val`` (Lightning validate; stage 1's held-out episodes) or ``test`` (Lightning test; the stage-1
            data module tests on its validation split, the probe data module on App. B's test split).
        limit_batches: evaluate only the first N batches (None: the whole split).
        metrics: names to keep (after the ``<split>/`` prefix is dropped); None keeps everything the model logs.
            A name the model did not log is an error naming the ones it did.
        seed: seeds the global RNGs just before the pass (None: leave them as they are).
        trainer: extra ``Trainer`` arguments (e.g. ``precision``), over the run's ``cfg.trainer``; the batches
            evaluated are this evaluator's to decide (``limit_batches``), not the trainer's.
    """

    name = "recon"

    def __init__(self, split: str = "val", limit_batches: int | None = None, metrics: Sequence[str] | None = None,
                 seed: int | None = 42, trainer: Mapping[str, Any] | None = None) -> None:
        if split not in SPLITS:
            raise ValueError(f"ReconEvaluator: split must be one of {SPLITS}, got {split!r}")
        if limit_batches is not None and (isinstance(limit_batches, bool) or int(limit_batches) < 1):
            raise ValueError(f"ReconEvaluator: limit_batches must be a positive integer or null, got {limit_batches!r}")
        self.split = split
        self.limit_batches = None if limit_batches is None else int(limit_batches)
        self.metrics = None if metrics is None else [str(m) for m in metrics]
        self.seed = None if seed is None else int(seed)
        self.trainer_kwargs = dict(trainer or {})

    @property
    def protocol(self) -> str:
        """How the numbers were measured, in one line (a zoo card stores it beside each metric)."""
        scope = f"the first {self.limit_batches} batches" if self.limit_batches else "every batch"
        return (f"gala_exp.eval.recon: the model's own {self.split} step over {scope} of the {self.split} split, "
                f"epoch means weighted by batch size, global seed {self.seed}")

    def make_trainer(self, cfg) -> Any:
        """A one-device Trainer from the run's ``cfg.trainer`` (precision, accelerator), without loggers,
        checkpoints or callbacks: evaluation writes nothing but its metrics."""
        import pytorch_lightning as pl

        from gala_exp.trainer import build_trainer

        # The evaluator alone decides what is measured: the run's trainer/debug settings that would change the
        # batches (limit_*_batches, fast_dev_run, overfit_batches) are overridden, or a card's numbers would mean
        # something else than its protocol says.
        limit = self.limit_batches if self.limit_batches is not None else 1.0
        kwargs: dict[str, Any] = {k: v for k, v in self.trainer_kwargs.items() if k not in ("callbacks", "logger")}
        kwargs.update(devices=1, num_nodes=1, strategy="auto", enable_checkpointing=False,
                      enable_model_summary=False, limit_val_batches=limit, limit_test_batches=limit,
                      fast_dev_run=False, overfit_batches=0.0)
        if cfg is not None and cfg.get("trainer") is not None:
            return build_trainer(cfg.trainer, callbacks=[], loggers=[], **kwargs)
        return pl.Trainer(accelerator="cpu", callbacks=[], logger=False, **kwargs)

    def evaluate(self, model: torch.nn.Module, datamodule: Any, trainer: Any = None) -> dict[str, float]:
        """Run the split through ``model`` and return ``{metric: value}`` (the ``<split>/`` prefix dropped)."""
        import pytorch_lightning as pl

        trainer = trainer if trainer is not None else self.make_trainer(None)
        if self.seed is not None:
            pl.seed_everything(self.seed, workers=True, verbose=False)
        run = trainer.validate if self.split == "val" else trainer.test
        out = run(model=model, datamodule=datamodule, verbose=False)
        logged = out[0] if out else {}
        prefix = f"{self.split}/"
        results = {k[len(prefix):]: float(v) for k, v in logged.items() if k.startswith(prefix)}
        if not results:
            raise ValueError(f"ReconEvaluator: {type(model).__name__} logged no '{prefix}*' metrics over the "
                             f"{self.split} split (logged: {sorted(logged)}); is it a stage-1 LatentActionModule, and "
                             "does the split have batches?")
        if self.metrics is not None:
            absent = [m for m in self.metrics if m not in results]
            if absent:
                raise KeyError(f"ReconEvaluator: metrics {absent} were not logged; the model logged {sorted(results)}")
            results = {m: results[m] for m in self.metrics}
        bad = sorted(k for k, v in results.items() if not math.isfinite(v))
        if bad:
            log.warning("recon: non-finite metric(s) %s", bad)  # kept: metrics.json records them as strings
        return results

    def __call__(self, model: torch.nn.Module, cfg, source: Any = None) -> dict[str, float]:
        """The eval task's entry (:func:`gala_exp.tasks.eval.evaluate`): build ``cfg.data``, then evaluate."""
        import hydra

        from gala_exp.models.factory import data_overrides_for

        datamodule = hydra.utils.instantiate(cfg.data, **data_overrides_for(model, cfg.data))
        return self.evaluate(model, datamodule, self.make_trainer(cfg))

    def __repr__(self) -> str:
        return (f"ReconEvaluator(split={self.split!r}, limit_batches={self.limit_batches}, metrics={self.metrics}, "
                f"seed={self.seed})")
