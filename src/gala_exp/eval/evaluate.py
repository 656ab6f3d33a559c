"""Evaluators and their plumbing: measure a zoo entry (or a Lightning checkpoint) without training (docs/design.md §13).

The ``eval`` task (:mod:`gala_exp.tasks.eval`) runs them::

    python run.py experiment=eval zoo=gala.mini evaluator=recon
    python run.py experiment=eval zoo=metis.mini evaluator=motion_probe
    python run.py experiment=eval ckpt_path=logs/train/runs/<time>/checkpoints/last.ckpt evaluator=recon

    cfg.zoo ───────► gala_exp.zoo.load (sha256, strict) ──────────────────────────┐
    cfg.ckpt_path ─► its run's .hydra/config.yaml + load_checkpoint (strict) ─────┴─► model (frozen, eval)
        ──► cfg.evaluator(model, cfg, source) ──► {metric: value} ──► table on stdout + metrics.json (tasks.main)

An evaluator is a ``_target_`` node of ``conf/evaluator/``: a callable ``(model, cfg, source) -> {name: float}``
with a ``name``, the ``split`` it measures and a ``protocol`` sentence — what a zoo card stores next to each
number (:func:`card_metrics`). ``recon`` is :class:`gala_exp.eval.recon.ReconEvaluator`; ``motion_probe`` is
:class:`MotionProbeEvaluator` (App. B's probe on the frozen model, through :mod:`gala_exp.eval.probe`).

Both sources go through :func:`gala_exp.sources.load_stage1`, as the motion probe's do.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import DictConfig, open_dict

log = logging.getLogger(__name__)

__all__ = ["ModelSource", "MotionProbeEvaluator", "card_metrics", "format_table", "load_model", "model_source",
           "run_evaluator"]


@dataclass(frozen=True)
class ModelSource:
    """Where the evaluated model comes from: a zoo entry name or a Lightning checkpoint path (exactly one)."""

    zoo: str | None = None
    ckpt_path: str | None = None

    def __post_init__(self) -> None:
        if (self.zoo is None) == (self.ckpt_path is None):
            raise ValueError(f"ModelSource needs exactly one of zoo / ckpt_path, got zoo={self.zoo!r}, "
                             f"ckpt_path={self.ckpt_path!r}")

    @property
    def label(self) -> str:
        """``zoo:<name>`` or the checkpoint path (what metrics.json records as the checkpoint)."""
        return f"zoo:{self.zoo}" if self.zoo is not None else str(self.ckpt_path)


def model_source(cfg: DictConfig) -> ModelSource:
    """``cfg.zoo`` or ``cfg.ckpt_path``; neither or both is a ValueError saying what to pass."""
    zoo_name, ckpt = cfg.get("zoo"), cfg.get("ckpt_path")
    if zoo_name and ckpt:
        raise ValueError(f"evaluate: both zoo={zoo_name!r} and ckpt_path={ckpt!r} are set; pass one")
    if not zoo_name and not ckpt:
        raise ValueError("evaluate: nothing to evaluate. Pass a zoo entry, e.g. `python run.py experiment=eval "
                         "zoo=gala.mini` (list them: `python -m gala_exp.zoo list`), or a stage-1 Lightning "
                         "checkpoint: `ckpt_path=<run>/checkpoints/last.ckpt`")
    return ModelSource(zoo=str(zoo_name)) if zoo_name else ModelSource(ckpt_path=str(ckpt))


def load_model(source: ModelSource, cfg: DictConfig | None = None) -> torch.nn.Module:
    """The model of ``source``, frozen and in eval mode (:func:`gala_exp.sources.load_stage1`): a zoo entry
    (hash-checked, strict), or a checkpoint rebuilt from its run's composed config (``cfg.ckpt_config`` overrides
    where that config is) and loaded strictly."""
    from gala_exp.sources import ZOO_PREFIX, load_stage1

    if source.zoo is not None:
        return load_stage1(ZOO_PREFIX + source.zoo)
    config = cfg.get("ckpt_config") if cfg is not None else None
    return load_stage1(str(source.ckpt_path), config=config)


def run_evaluator(evaluator: Any, model: torch.nn.Module, cfg: DictConfig, source: ModelSource) -> dict[str, float]:
    """``evaluator(model, cfg, source)``, its result checked to be a mapping of numbers (-> floats)."""
    if not callable(evaluator):
        raise TypeError(f"cfg.evaluator built a {type(evaluator).__name__}, which is not callable")
    result = evaluator(model=model, cfg=cfg, source=source)
    if isinstance(result, tuple):  # a task-style (metrics, checkpoint)
        result = result[0]
    if not isinstance(result, Mapping) or not result:
        raise TypeError(f"evaluator {getattr(evaluator, 'name', evaluator)!r} returned {result!r}; expected a "
                        "non-empty mapping of metric name -> number")
    out: dict[str, float] = {}
    for k, v in result.items():
        v = v.item() if isinstance(v, torch.Tensor) and v.numel() == 1 else v
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise TypeError(f"evaluator metric {k!r} is {v!r}, not a number")
        out[str(k)] = float(v)
    return out


def card_metrics(results: Mapping[str, float], evaluator: Any, *, seeds: Iterable[int]) -> list[dict[str, Any]]:
    """Zoo card metric entries for ``results``: name, value, evaluator name, protocol, seeds, split.

    A non-finite value is an error (a card records measured numbers; a NaN means the run is broken)."""
    bad = sorted(k for k, v in results.items() if not math.isfinite(float(v)))
    if bad:
        raise ValueError(f"metrics {bad} are not finite ({ {k: results[k] for k in bad} }); nothing is published")
    seeds = [int(s) for s in seeds]
    return [{"name": k, "value": float(v), "evaluator": str(evaluator.name), "protocol": str(evaluator.protocol),
             "seeds": seeds, "split": str(evaluator.split)} for k, v in results.items()]


def format_table(metrics: Mapping[str, float], title: str = "") -> str:
    """A two-column plain-text table (metrics in the evaluator's order)."""
    rows = [(k, f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in metrics.items()]
    w = max([len("metric"), *(len(k) for k, _ in rows)])
    v = max([len("value"), *(len(x) for _, x in rows)])
    lines = ([title] if title else []) + [f"{'metric':<{w}}  {'value':>{v}}", f"{'-' * w}  {'-' * v}"]
    lines += [f"{k:<{w}}  {x:>{v}}" for k, x in rows]
    return "\n".join(lines)


class MotionProbeEvaluator:
    """App. B's motion probe on the frozen model (``evaluator=motion_probe``): delegates to
    :func:`gala_exp.eval.probe.run_probe` with the run's ``probe`` group (``experiment=eval`` adds
    ``conf/probe/app_b.yaml``), the probed model set to this evaluation's source.

    The probe task loads its frozen encoder itself from the same source (``zoo.load`` again for a zoo entry: the
    probe caches embeddings keyed on the model and moves it to its own device), so ``model`` is not reused.

    Args:
        method: the probed method (``gala`` ... ``native_kinematics``); None = the zoo card's ``arch`` (or
            ``probe.method`` for a checkpoint).
        visual_partner: OPFA only: GALA w/o PC's model (``zoo:<name>`` or a checkpoint), whose visual latent App. B
            pairs OPFA with; None = ``probe.visual_ckpt``, else ``zoo:gala_wo_pc.<tag>`` for an OPFA zoo entry.
    """

    name = "motion_probe"
    split = "test"

    def __init__(self, method: str | None = None, visual_partner: str | None = None) -> None:
        self.method = method
        self.visual_partner = visual_partner

    @property
    def protocol(self) -> str:
        return ("App. B motion probe (conf/probe/app_b.yaml) on the frozen encoder's cached embeddings: test-split "
                "errors of the best-validation checkpoint; one probe seed per run")

    def __call__(self, model: torch.nn.Module, cfg: DictConfig, source: ModelSource) -> dict[str, float]:
        from gala_exp.eval import probe as probe_protocol
        from gala_exp.models import methods

        if cfg.get("probe") is None:
            raise KeyError("evaluator=motion_probe needs the probe group (conf/probe/app_b.yaml); experiment=eval "
                           "adds it, or pass +probe=app_b")
        card = None
        if source.zoo is not None:
            from gala_exp import zoo

            card = zoo.card(source.zoo)
        method = self.method or (card.arch if card is not None else str(cfg.probe.method))
        if method not in methods.names():
            raise ValueError(f"motion_probe: method {method!r} is not one of {list(methods.names())}; set "
                             "evaluator.method")
        partner = self.visual_partner or cfg.probe.get("visual_ckpt")
        visual_partner = methods.get(method).visual_partner
        if visual_partner is not None and not partner and card is not None:
            partner = f"{probe_protocol.ZOO_PREFIX}{visual_partner}.{card.tag}"
        sub = copy.deepcopy(cfg)
        with open_dict(sub):
            sub.zoo = source.zoo
            sub.probe.method = method
            sub.probe.stage1_ckpt = source.ckpt_path
            sub.probe.visual_ckpt = partner
            if source.ckpt_path is not None and cfg.get("ckpt_config"):
                sub.probe.stage1_config = cfg.ckpt_config
        metrics, _ = probe_protocol.run_probe(sub)
        return dict(metrics)
