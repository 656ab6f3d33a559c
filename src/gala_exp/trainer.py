"""The one place a Lightning ``Trainer`` is built: the run's ``trainer`` node, the callbacks and loggers it gets.

Every trainer of the framework comes from here — the fit task's, the motion probe's and the recon evaluator's — so
the combination rules (a learning-rate monitor needs a logger, a progress-bar callback needs the progress bar) hold
for all of them.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import hydra

from gala_exp import resolvers

log = logging.getLogger(__name__)

__all__ = ["build_trainer", "compatible_callbacks", "instantiate_nodes", "native_bf16_precision"]


def native_bf16_precision(fallback: str = "32-true") -> str:
    """``"bf16-mixed"`` where this machine's CPU has bfloat16 instructions (AVX512-BF16, or AMX), else ``fallback``.
    Table VI trains stage 1 in bf16-mixed; on a CPU without the instructions oneDNN emulates bf16 (and reports it
    "supported"), and the mixed step is slower than fp32, so there the run stays in ``fallback``.

    ``${gala:cpu_precision}`` in a config (experiment=stage1): resolved on the machine that runs it. The run's
    ``.hydra/config.yaml`` keeps the interpolation (Hydra writes the config unresolved); the value the run took is
    in its logger's resolved hyperparameters (``csv/hparams.yaml``: ``trainer.precision``).
    """
    import torch

    cpu = getattr(torch, "cpu", None)
    checks = [getattr(cpu, name, None) for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")]
    native = any(bool(check()) for check in checks if check is not None)
    return "bf16-mixed" if native else str(fallback)


resolvers.add("cpu_precision", native_bf16_precision)


def instantiate_nodes(nodes: Mapping | None) -> list:
    """Instantiate every `_target_` node of a group such as `callbacks` or `logger` (null entries skipped)."""
    if not nodes:
        return []
    return [hydra.utils.instantiate(node) for node in nodes.values() if node is not None and "_target_" in node]


def compatible_callbacks(callbacks: Sequence, *, has_logger: bool, progress_bar: bool) -> list:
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


def build_trainer(trainer_node: Any, *, callbacks: Sequence = (), loggers: Sequence = (), **overrides: Any):
    """``trainer_node`` (a `_partial_` Trainer node, e.g. ``cfg.trainer``) called with the compatible callbacks,
    the loggers (``False`` when there are none) and ``overrides`` (Trainer arguments over the node's)."""
    progress_bar = overrides.get("enable_progress_bar", trainer_node.get("enable_progress_bar", True))
    kept = compatible_callbacks(callbacks, has_logger=bool(loggers), progress_bar=bool(progress_bar))
    return hydra.utils.instantiate(trainer_node)(callbacks=kept, logger=list(loggers) or False, **overrides)
