"""Where an evaluated (frozen) stage-1 model comes from: a zoo entry (``zoo:<name>``) or a Lightning checkpoint.

::

    "zoo:<name>" ──► gala_exp.zoo.load (sha256, strict) ────────────────────────────────────┐
    "<run>/checkpoints/last.ckpt" ──► <run>/.hydra/config.yaml's model node ──► load_checkpoint (strict) ┴─► frozen

Used by the eval task's model loading (:func:`gala_exp.eval.evaluate.load_model`) and by the motion probe
(:mod:`gala_exp.eval.probe`): one way to turn a source string into a model.
"""

from __future__ import annotations

import importlib
import logging
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from gala_exp.models.factory import load_checkpoint

__all__ = ["ZOO_PREFIX", "load_stage1", "run_config_of"]

log = logging.getLogger(__name__)

ZOO_PREFIX = "zoo:"


def _check_steps(source: str, steps: Any, expected: int) -> None:
    if steps is None:
        log.warning("stage-1 model %s does not record its training steps; expected %d (model.stage1.expect_steps)",
                    source, expected)
    elif int(steps) != int(expected):
        raise ValueError(f"stage-1 model {source!r} was trained for {int(steps)} steps, but this experiment expects "
                         f"the {int(expected)}-step tokenizer (Table VII); pass the right checkpoint, or waive the "
                         "check with model.stage1.expect_steps=null")


def run_config_of(ckpt: Path) -> Path:
    """The composed config of the run that wrote ``ckpt``: ``<run>/.hydra/config.yaml`` above it (<= 3 levels)."""
    for parent in list(ckpt.resolve().parents)[:3]:
        candidate = parent / ".hydra" / "config.yaml"
        if candidate.exists():
            return candidate
    raise FileNotFoundError(f"no .hydra/config.yaml found above {ckpt} to rebuild its model from; pass the stage-1 "
                            "run's composed config as probe.stage1_config")


def load_stage1(source: str, *, config: str | None = None, expect_geometry: str | None = None,
                expect_steps: int | None = None) -> torch.nn.Module:
    """A frozen (eval, no grad) stage-1 model from ``zoo:<name>`` or a Lightning checkpoint path.

    A checkpoint is rebuilt from the ``model`` node of its run's composed config (``config``, default: the
    ``.hydra/config.yaml`` of the run directory above it) and loaded strictly. ``expect_geometry`` checks the
    variant (e.g. METIS needs ``hand_motion``), so a checkpoint given for the wrong method fails here, by name.
    ``expect_steps`` checks the training steps behind the weights (a zoo card's ``data.steps``, a checkpoint's
    ``global_step``; Table VII: 35,000): a known count that differs is refused (a ValueError naming the override
    that waives it), an unknown one is logged as a warning.
    """
    steps: int | None = None
    if source.startswith(ZOO_PREFIX):
        name = source[len(ZOO_PREFIX):]
        try:
            zoo = importlib.import_module("gala_exp.zoo")
        except ModuleNotFoundError as exc:
            if exc.name != "gala_exp.zoo":  # the zoo exists but one of its own imports is missing: show that
                raise
            raise RuntimeError(f"zoo entry {name!r} asked for, but gala_exp.zoo is not available in this checkout; "
                               "pass a Lightning checkpoint (probe.stage1_ckpt / probe.checkpoints.<method>)") from exc
        if expect_steps is not None:
            steps = zoo.card(name).data.get("steps")
            _check_steps(source, steps, expect_steps)
        model = zoo.load(name)
    else:
        ckpt = Path(source)
        if not ckpt.exists():
            raise FileNotFoundError(f"stage-1 checkpoint {ckpt} does not exist")
        if expect_steps is not None:
            state = torch.load(ckpt, map_location="cpu", weights_only=False, mmap=True)
            steps = state.get("global_step") if isinstance(state, dict) else None
            _check_steps(source, steps, expect_steps)
        config_path = config or run_config_of(ckpt)
        run_cfg = OmegaConf.load(config_path)
        if "model" not in run_cfg:
            raise KeyError(f"the config {config_path} has no 'model' node")
        model = load_checkpoint(ckpt, run_cfg.model)
    geometry = getattr(getattr(model, "geometry", None), "name", None)
    if expect_geometry is not None and geometry != expect_geometry:
        raise ValueError(f"stage-1 model {source!r} has geometry {geometry!r}, but this method needs "
                         f"{expect_geometry!r}")
    model.eval()
    for p in model.parameters():
        p.requires_grad_(False)
    return model
