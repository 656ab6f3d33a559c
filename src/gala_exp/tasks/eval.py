"""The `eval` task: measure a zoo entry (or a Lightning checkpoint) with ``cfg.evaluator``, without training.

::

    python run.py experiment=eval zoo=gala.mini evaluator=recon
    python run.py experiment=eval zoo=metis.mini evaluator=motion_probe
    python run.py experiment=eval ckpt_path=logs/train/runs/<time>/checkpoints/last.ckpt evaluator=recon

The model comes from :func:`gala_exp.eval.evaluate.load_model`, the evaluator from its `_target_` node
(``conf/evaluator/``); the numbers go to stdout as a table and to ``metrics.json``.
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig

from gala_exp.eval.evaluate import format_table, load_model, model_source, run_evaluator
from gala_exp.tasks.runs import hydra_choices

log = logging.getLogger(__name__)

__all__ = ["evaluate"]


def evaluate(cfg: DictConfig) -> tuple[dict[str, float], str]:
    """The ``eval`` task (module docstring). Returns (metrics, source label) for ``gala_exp.tasks.main``'s
    metrics.json.

    The data come from ``cfg.data``: evaluate a zoo entry on the data it was trained for (its card's ``data``; a
    different data config is allowed, and logged as a warning, since sizes such as ``num_points`` must still agree).
    """
    source = model_source(cfg)
    if cfg.get("evaluator") is None:
        raise ValueError("evaluate: no evaluator configured; add evaluator=recon or evaluator=motion_probe")
    if source.zoo is not None:
        from gala_exp import zoo

        card = zoo.card(source.zoo)  # unknown names fail here, with the closest ones, before any work
        data = hydra_choices().get("data")
        if data is not None and data != card.data.get("dataset"):
            log.warning("evaluating %s (trained on data=%s) on data=%s", card.name, card.data.get("dataset"), data)
    model = load_model(source, cfg)
    evaluator = hydra.utils.instantiate(cfg.evaluator)
    metrics = run_evaluator(evaluator, model, cfg, source)
    print(format_table(metrics, title=f"{getattr(evaluator, 'name', 'evaluator')} on {source.label}"))
    return metrics, source.label
