"""Run bookkeeping shared by the tasks: ``metrics.json``, the Hydra job's overrides and choices, ``ckpt_path``.

Each job writes ``metrics.json`` into its run directory — metrics, status, seed, command-line overrides, git commit
(:func:`gala_exp.provenance.git_sha`) and checkpoint — so sweep tables are built from files, never from logs.
"""

from __future__ import annotations

import json
import logging
import math
import os
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from gala_exp.provenance import git_sha

log = logging.getLogger(__name__)

__all__ = ["METRICS_FILE", "hydra_choices", "overrides", "resolve_ckpt_path", "write_metrics"]

METRICS_FILE = "metrics.json"


def overrides() -> list[str]:
    """The command-line overrides of this job (empty when not run under Hydra, e.g. from a test's compose)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


def hydra_choices() -> dict[str, Any]:
    """The config group choices of the running Hydra job (``{"model": "gala", "data": "mini", ...}``); empty
    outside one (tests compose configs directly)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return dict(HydraConfig.get().runtime.choices)
    except ValueError:
        return {}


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
                  status: str = "ok", error: str | None = None, seconds: float | None = None,
                  code_version: str | None = None) -> Path:
    """Write `metrics.json` atomically (temporary file + rename) and return its path. ``code_version``: the git sha
    the run started from (:func:`gala_exp.tasks.main` takes it before the task runs; default: now)."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "status": status,
        "metrics": _to_builtin(metrics),
        "seed": cfg.get("seed"),
        "task_name": cfg.get("task_name"),
        "overrides": overrides(),
        "git_sha": code_version if code_version is not None else git_sha(),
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
