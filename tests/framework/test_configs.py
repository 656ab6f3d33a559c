"""Every option of every config group composes, and instantiates (or fails with its documented clear error)."""

from __future__ import annotations

from pathlib import Path

import hydra
import pytest
import torch
from omegaconf import OmegaConf

from gala_testing import CONF, compose_config

# Groups whose options are whole-config overlays (`# @package _global_`) or Hydra's own settings.
GLOBAL_GROUPS = {"experiment", "debug", "hydra"}


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def _top_groups() -> list[str]:
    return sorted(p.name for p in CONF.iterdir() if p.is_dir())


def test_every_group_has_options():
    for group in _top_groups():
        assert _options(group) or any((CONF / group).iterdir()), group


@pytest.mark.parametrize("option", _options("experiment") + _options("debug"))
def test_global_overlays_compose(option, tmp_path):
    group = "experiment" if (CONF / "experiment" / f"{option}.yaml").exists() else "debug"
    cfg = compose_config([f"{group}={option}"], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)  # every interpolation resolves
    assert cfg.seed == 42


@pytest.mark.parametrize("option", _options("trainer"))
def test_trainer_options(option, tmp_path):
    cfg = compose_config([f"trainer={option}"], tmp_path=tmp_path)
    make = hydra.utils.instantiate(cfg.trainer)
    needs_gpu = cfg.trainer.accelerator == "gpu"
    if needs_gpu and not torch.cuda.is_available():
        from lightning_fabric.utilities.exceptions import MisconfigurationException

        with pytest.raises(MisconfigurationException, match="(?i)gpu|cuda"):
            make(callbacks=[], logger=False)
        return
    trainer = make(callbacks=[], logger=False)
    assert trainer.num_devices == cfg.trainer.devices


@pytest.mark.parametrize("option", _options("logger"))
def test_logger_options(option, tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    cfg = compose_config([f"logger={option}"], tmp_path=tmp_path)
    loggers = [hydra.utils.instantiate(node) for node in cfg.logger.values()]
    for lg in loggers:
        lg.log_metrics({"x": 1.0}, step=0)
        lg.finalize("success")
    if option == "wandb":
        assert cfg.logger.wandb.mode == "offline"
        assert list(Path(cfg.paths.output_dir).rglob("offline-run-*")), "wandb wrote no offline run"
    if option == "none":
        assert loggers == []


@pytest.mark.parametrize("option", _options("callbacks"))
def test_callback_options(option, tmp_path):
    cfg = compose_config([f"callbacks={option}"], tmp_path=tmp_path)
    callbacks = [hydra.utils.instantiate(node) for node in cfg.callbacks.values()]
    assert len(callbacks) == len(cfg.callbacks)


@pytest.mark.parametrize("option", _options("task"))
def test_task_options_resolve_to_callables(option, tmp_path):
    cfg = compose_config([f"task={option}"], tmp_path=tmp_path)
    assert callable(hydra.utils.instantiate(cfg.task))


def test_defaults_seed_and_paths(tmp_path):
    cfg = compose_config([], tmp_path=tmp_path)
    assert cfg.seed == 42
    assert cfg.paths.output_dir == str(tmp_path / "out")
    assert cfg.zoo is None
