"""The `probe` task: train and test App. B's motion probe on a frozen stage-1 model's cached embeddings.

``python run.py experiment=probe probe.method=metis probe.stage1_ckpt=logs/stage1/runs/<time>/checkpoints/last.ckpt``

Settings: the ``probe`` group (``conf/probe/app_b.yaml``; the probe network is its ``probe.model`` `_target_` node).
The protocol — resume, stage-1 sources, embeddings, training, test — is :func:`gala_exp.eval.probe.run_probe`, which
the ``motion_probe`` evaluator runs too.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

from gala_exp.eval.probe import run_probe

__all__ = ["probe"]


def probe(cfg: DictConfig) -> tuple[dict[str, Any], str | None]:
    """Train and test the probe of ``cfg.probe.method``. Returns (metrics, best checkpoint) for ``metrics.json``."""
    return run_probe(cfg)
