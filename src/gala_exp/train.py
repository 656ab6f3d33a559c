"""Run one configured job: seed, dispatch to the task, write `metrics.json` into the run directory.

`main(cfg)` is what `run.py` calls. The task (`cfg.task`, a `_partial_` node) is the function that does the
work — `fit` below trains with Lightning, `gala_exp.eval.viz.show_embodiments` draws pictures — and returns a
dict of metrics. Whatever it returns, `metrics.json` records it with the seed, the command-line overrides, the git
commit and the checkpoint, so sweep tables are built from files, never from logs.
"""

from __future__ import annotations

import json
import logging
import math
import os
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)

METRICS_FILE = "metrics.json"


def git_sha(root: str | os.PathLike | None = None, paths: Sequence[str] | None = None) -> str | None:
    """The repository's HEAD commit (with `-dirty` when tracked files have uncommitted changes), or None outside git.

    ``paths``: only changes under these (repository-relative) paths count as dirty, e.g. the code that built a zoo
    entry (:data:`gala_exp.zoo.CODE_PATHS`), so that entries published one after another do not mark each other
    dirty. None: any tracked file."""
    root = Path(root or os.environ.get("GALA_ROOT", ".")).resolve()
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, check=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", *(paths or [])],
                               cwd=root, capture_output=True, text=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return sha + ("-dirty" if dirty else "")


def _overrides() -> list[str]:
    """The command-line overrides of this job (empty when not run under Hydra, e.g. from a test's compose)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


def _to_builtin(value: Any) -> Any:
    """Tensors and numpy scalars -> plain floats/ints so metrics.json is portable."""
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 0) == 0:
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # JSON has no NaN/inf; keep it visible rather than dropping it
    if isinstance(value, dict):
        return {str(k): _to_builtin(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_builtin(v) for v in value]
    return value


def write_metrics(output_dir: str | os.PathLike, metrics: dict, cfg: DictConfig, *, checkpoint: str | None = None,
                  status: str = "ok", error: str | None = None, seconds: float | None = None) -> Path:
    """Write `metrics.json` atomically (temporary file + rename) and return its path."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "status": status,
        "metrics": _to_builtin(metrics),
        "seed": cfg.get("seed"),
        "task_name": cfg.get("task_name"),
        "overrides": _overrides(),
        "git_sha": git_sha(),
        "checkpoint": checkpoint,
        "seconds": seconds,
    }
    if error is not None:
        record["error"] = error
    path = out / METRICS_FILE
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, path)
    return path


def main(cfg: DictConfig) -> dict:
    """Seed everything, run `cfg.task`, write metrics.json. Returns the metrics dict."""
    import pytorch_lightning as pl

    output_dir = Path(cfg.paths.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    pl.seed_everything(int(cfg.seed), workers=True)
    if cfg.get("torch_threads"):
        import torch

        torch.set_num_threads(int(cfg.torch_threads))
    task = hydra.utils.instantiate(cfg.task)
    start = time.time()
    try:
        result = task(cfg)
    except BaseException as exc:  # record the failure (sweeps list it as failed), then re-raise
        write_metrics(output_dir, {}, cfg, status="failed", error=f"{type(exc).__name__}: {exc}",
                      seconds=time.time() - start)
        raise
    metrics, checkpoint = (result or {}), None
    if isinstance(metrics, tuple):
        metrics, checkpoint = metrics
    path = write_metrics(output_dir, metrics, cfg, checkpoint=checkpoint, seconds=time.time() - start)
    log.info("wrote %s", path)
    return metrics


def _instantiate_dict(nodes: DictConfig | None) -> list:
    """Instantiate every `_target_` node of a group such as `callbacks` or `logger` (null entries skipped)."""
    if not nodes:
        return []
    return [hydra.utils.instantiate(node) for node in nodes.values() if node is not None and "_target_" in node]


def _compatible_callbacks(callbacks: list, *, has_logger: bool, progress_bar: bool) -> list:
    """Drop the callbacks a configuration combination cannot run, instead of failing at Trainer start-up.

    A learning-rate monitor needs a logger (`logger=none`), and a progress-bar callback contradicts
    `trainer.enable_progress_bar=false`.
    """
    from pytorch_lightning.callbacks import LearningRateMonitor, ProgressBar

    kept = []
    for cb in callbacks:
        if isinstance(cb, LearningRateMonitor) and not has_logger:
            log.info("no logger: dropping %s", type(cb).__name__)
            continue
        if isinstance(cb, ProgressBar) and not progress_bar:
            continue
        kept.append(cb)
    return kept


def build(cfg: DictConfig):
    """Instantiate data, model, callbacks, logger, trainer — in that order — from their `_target_` nodes."""
    datamodule = hydra.utils.instantiate(cfg.data)
    model = hydra.utils.instantiate(cfg.model)
    callbacks = _instantiate_dict(cfg.get("callbacks"))
    loggers = _instantiate_dict(cfg.get("logger"))
    callbacks = _compatible_callbacks(callbacks, has_logger=bool(loggers),
                                      progress_bar=bool(cfg.trainer.get("enable_progress_bar", True)))
    trainer = hydra.utils.instantiate(cfg.trainer)(callbacks=callbacks, logger=loggers or False)
    return datamodule, model, callbacks, loggers, trainer


def resolve_ckpt_path(ckpt_path: str | None, output_dir: Path) -> str | None:
    """`last` -> this run directory's `checkpoints/last.ckpt` (None if the run has not saved one yet)."""
    if ckpt_path in (None, "", "null"):
        return None
    if ckpt_path == "last":
        last = output_dir / "checkpoints" / "last.ckpt"
        if not last.exists():
            log.warning("ckpt_path=last but %s does not exist: starting from scratch", last)
            return None
        return str(last)
    if not Path(ckpt_path).exists():
        raise FileNotFoundError(f"ckpt_path={ckpt_path!r} does not exist")
    return ckpt_path


def _log_collapse_checks(metrics: dict) -> None:
    """Log whether the latent carries the motion (gala_exp.eval.collapse), when the run validated."""
    from gala_exp.eval.collapse import collapse_checks, format_checks

    try:
        checks = collapse_checks({k: float(v) for k, v in metrics.items() if k.startswith("val/")})
    except ValueError as exc:  # no diagnostics (no validation ran) or non-finite ones: say so, judge nothing
        log.info("latent checks skipped: %s", exc)
        return
    log.info("%s", format_checks(checks))


def fit(cfg: DictConfig) -> tuple[dict, str | None]:
    """The `fit` task: train, validate, checkpoint, optionally test. Returns (metrics, best or last checkpoint)."""
    output_dir = Path(cfg.paths.output_dir)
    datamodule, model, callbacks, loggers, trainer = build(cfg)
    for lg in loggers:
        lg.log_hyperparams(OmegaConf.to_container(cfg, resolve=True))
    trainer.fit(model=model, datamodule=datamodule, ckpt_path=resolve_ckpt_path(cfg.get("ckpt_path"), output_dir))
    metrics = {k: v for k, v in trainer.callback_metrics.items()}
    if cfg.get("test"):
        trainer.test(model=model, datamodule=datamodule, ckpt_path=None)
        metrics.update(trainer.callback_metrics)
    metrics["global_step"] = trainer.global_step
    _log_collapse_checks(metrics)
    checkpoint = None
    if trainer.checkpoint_callback is not None:
        checkpoint = trainer.checkpoint_callback.best_model_path or trainer.checkpoint_callback.last_model_path or None
    return metrics, checkpoint
