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
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from gala_exp.eval.evaluate import format_table, load_model, model_source, run_evaluator
from gala_exp.tasks.runs import hydra_choices

log = logging.getLogger(__name__)

__all__ = ["data_differences", "evaluate"]


def data_differences(card: Any, cfg: DictConfig, data_choice: str | None = None) -> list[str]:
    """How the run's data config differs from what zoo entry ``card`` was trained for: its ``data.dataset`` (the
    ``data`` group choice, ``data_choice`` or the running job's) and every field of its ``data.contract``
    (``gala_exp.zoo.contract``; a card without one is compared by dataset name only)."""
    from gala_exp.tasks.publish import data_contract
    from gala_exp.zoo.contract import contract_differences

    data = data_choice if data_choice is not None else hydra_choices().get("data")
    diffs = []
    if data is not None and data != card.data.get("dataset"):
        diffs.append(f"dataset: card {card.data.get('dataset')!r}, data config {data!r}")
    contract = card.data.get("contract")
    if contract is not None and cfg.get("data") is not None:
        current = data_contract(OmegaConf.to_container(cfg.data, resolve=True), corpus=data)
        diffs += [d for d in contract_differences(contract, current) if not d.startswith("corpus:")]
    return diffs


def evaluate(cfg: DictConfig) -> tuple[dict[str, float], str]:
    """The ``eval`` task (module docstring). Returns (metrics, source label) for ``gala_exp.tasks.main``'s
    metrics.json.

    The data come from ``cfg.data``: evaluate a zoo entry on the data it was trained for (its card's ``data`` and
    ``data.contract``; a different data config is allowed, and every difference is logged as a warning
    (:func:`data_differences`), since sizes such as ``num_points`` must still agree).
    """
    source = model_source(cfg)
    if cfg.get("evaluator") is None:
        raise ValueError("evaluate: no evaluator configured; add evaluator=recon or evaluator=motion_probe")
    if source.zoo is not None:
        from gala_exp import zoo

        card = zoo.card(source.zoo)  # unknown names fail here, with the closest ones, before any work
        diffs = data_differences(card, cfg)
        if diffs:
            log.warning("evaluating %s on a data config that differs from its card's data contract (the card's "
                        "metrics do not apply): %s", card.name, "; ".join(diffs))
    model = load_model(source, cfg)
    evaluator = hydra.utils.instantiate(cfg.evaluator)
    metrics = run_evaluator(evaluator, model, cfg, source)
    print(format_table(metrics, title=f"{getattr(evaluator, 'name', 'evaluator')} on {source.label}"))
    return metrics, source.label
