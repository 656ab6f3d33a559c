"""The `fit` task: train the configured model on the configured data with Lightning, then (optionally) test.

``python run.py experiment=stage1`` — data, model, callbacks, logger, trainer are built in that order from their
`_target_` nodes. The callbacks are the run's ``callbacks`` group plus the stage's own (``stage.callbacks``): the
post-fit checks a stage chooses, e.g. stage 1's latent collapse checks (``gala_exp.callbacks.CollapseChecks``).
"""

from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from gala_exp.models.factory import instantiate_model
from gala_exp.tasks.runs import resolve_ckpt_path
from gala_exp.trainer import build_trainer, instantiate_nodes

__all__ = ["build", "fit"]


def build(cfg: DictConfig):
    """Instantiate data, model, callbacks, logger, trainer — in that order — from their `_target_` nodes.

    Returns ``(datamodule, model, callbacks, loggers, trainer)``; ``callbacks`` are the ones the trainer runs."""
    datamodule = hydra.utils.instantiate(cfg.data)
    model = instantiate_model(cfg.model)
    stage = cfg.get("stage")
    callbacks = instantiate_nodes(cfg.get("callbacks")) + instantiate_nodes(stage.get("callbacks") if stage else None)
    loggers = instantiate_nodes(cfg.get("logger"))
    trainer = build_trainer(cfg.trainer, callbacks=callbacks, loggers=loggers)
    kept = [cb for cb in callbacks if any(cb is c for c in trainer.callbacks)]  # what build_trainer let through
    return datamodule, model, kept, loggers, trainer


def fit(cfg: DictConfig) -> tuple[dict, str | None]:
    """Train, validate, checkpoint, optionally test. Returns (metrics, best or last checkpoint)."""
    output_dir = Path(cfg.paths.output_dir)
    datamodule, model, _, loggers, trainer = build(cfg)
    for lg in loggers:
        lg.log_hyperparams(OmegaConf.to_container(cfg, resolve=True))
    trainer.fit(model=model, datamodule=datamodule, ckpt_path=resolve_ckpt_path(cfg.get("ckpt_path"), output_dir))
    metrics = {k: v for k, v in trainer.callback_metrics.items()}
    if cfg.get("test"):
        trainer.test(model=model, datamodule=datamodule, ckpt_path=None)
        metrics.update(trainer.callback_metrics)
    metrics["global_step"] = trainer.global_step
    checkpoint = None
    if trainer.checkpoint_callback is not None:
        checkpoint = trainer.checkpoint_callback.best_model_path or trainer.checkpoint_callback.last_model_path or None
    return metrics, checkpoint
