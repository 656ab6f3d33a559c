"""Every option of every config group composes, and instantiates (or fails with its documented clear error)."""

from __future__ import annotations

from pathlib import Path

import hydra
import pytest
import torch
from omegaconf import OmegaConf

from gala_testing import CONF, compose_config

# Groups whose options are whole-config overlays (`# @package _global_`) or Hydra's own settings.
GLOBAL_GROUPS = {"experiment", "debug", "hydra", "local"}
# Files in a group that are the shared part of its options, not options of their own (model/base.yaml leaves the
# geometry mandatory; every model/<method>.yaml starts from it).
NOT_OPTIONS = {"model": {"base"}}


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml") if p.stem not in NOT_OPTIONS.get(group, ()))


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


@pytest.mark.parametrize("option", _options("local"))
def test_local_options_compose(option, tmp_path):
    cfg = compose_config([f"local={option}"], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)
    assert cfg.seed == 42


def test_local_default_is_optional_and_merged_after_the_experiment(tmp_path):
    """conf/local/default.yaml (untracked) is merged when present, after the experiment; absent, nothing changes."""
    import shutil

    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    (conf / "local" / "default.yaml").unlink(missing_ok=True)  # this machine's own, if it has one
    plain = compose_config(["experiment=stage1"], tmp_path=tmp_path, conf_dir=conf)
    (conf / "local" / "default.yaml").write_text("# @package _global_\ntorch_threads: 7\n")
    local = compose_config(["experiment=stage1"], tmp_path=tmp_path, conf_dir=conf)
    assert (plain.torch_threads, local.torch_threads) == (2, 7)
    assert compose_config(["experiment=stage1", "~local"], tmp_path=tmp_path, conf_dir=conf).torch_threads == 2


def test_debug_options_build_on_debug_default(tmp_path):
    """debug/default forces one CPU device and no logger; fdr, overfit and limit start from it."""
    base = compose_config(["debug=default", "trainer=gpu"], tmp_path=tmp_path)
    assert (base.trainer.accelerator, base.trainer.devices, base.task_name, dict(base.logger)) == ("cpu", 1, "debug",
                                                                                                    {})
    for option in ("fdr", "overfit", "limit"):
        text = (CONF / "debug" / f"{option}.yaml").read_text()
        assert "\n  - default " in text, f"debug/{option}.yaml does not start from debug/default"
        cfg = compose_config([f"debug={option}", "trainer=gpu"], tmp_path=tmp_path)
        assert (cfg.trainer.accelerator, cfg.trainer.devices, cfg.task_name) == ("cpu", 1, "debug")
    assert "csv" in compose_config(["debug=limit"], tmp_path=tmp_path).logger  # a complete run: logging on
    assert not compose_config(["debug=fdr"], tmp_path=tmp_path).callbacks  # fast dev run: no checkpoints


def test_no_debug_is_the_default(tmp_path):
    cfg = compose_config([], tmp_path=tmp_path)
    assert cfg.task_name == "train" and cfg.trainer.accelerator == "cpu" and "csv" in cfg.logger
    assert cfg.trainer.fast_dev_run is False and cfg.trainer.overfit_batches == 0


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
    try:
        for lg in loggers:
            lg.log_metrics({"x": 1.0}, step=0)
            lg.finalize("success")
    finally:
        if option == "wandb":
            # Lightning's finalize leaves the wandb run open; its wandb-core service then spun at ~95% of a core for
            # the rest of the pytest process (measured: the suite after this test ran at half speed on 2 cores).
            import wandb

            wandb.finish()
            wandb.teardown()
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


@pytest.mark.parametrize("option", _options("data"))
def test_data_options_instantiate_and_fail_clearly_without_their_roots(option, tmp_path):
    """Every data config builds a DataModule; a real dataset whose root is absent fails at setup(), naming it."""
    cfg = compose_config([f"data={option}", "data.build_if_missing=false"], tmp_path=tmp_path,
                         data_dir=tmp_path / "no_data_here")
    dm = hydra.utils.instantiate(cfg.data)
    with pytest.raises((FileNotFoundError, ValueError), match=str(tmp_path / "no_data_here").replace(".", r"\.")
                       + "|GALA_|root"):
        dm.setup("fit")


@pytest.mark.parametrize("option", _options("model"))
def test_model_options_instantiate(option, tmp_path):
    cfg = compose_config([f"model={option}"], tmp_path=tmp_path)
    model = hydra.utils.instantiate(cfg.model)
    assert sum(p.numel() for p in model.parameters()) > 0


@pytest.mark.parametrize("group,option", [("visual", o) for o in _options("encoder/visual")]
                         + [("points", o) for o in _options("encoder/points")])
def test_encoder_options_instantiate_or_say_what_is_missing(group, option, tmp_path, monkeypatch):
    monkeypatch.delenv("GALA_DINOV2_WEIGHTS", raising=False)
    key = "visual_encoder" if group == "visual" else "point_encoder"
    cfg = compose_config([f"encoder/{group}@model.{key}={option}"], tmp_path=tmp_path)
    node = cfg.model[key]
    if option == "dinov2":  # frozen DINOv2 needs local weights; nothing is downloaded
        from hydra.errors import InstantiationException

        with pytest.raises(InstantiationException, match="FileNotFoundError.*dinov2_vits14.*Nothing is downloaded"):
            hydra.utils.instantiate(node)
        return
    assert isinstance(hydra.utils.instantiate(node), torch.nn.Module)


@pytest.mark.parametrize("option", _options("evaluator"))
def test_evaluator_options_instantiate(option, tmp_path):
    cfg = compose_config(["experiment=eval", f"evaluator={option}"], tmp_path=tmp_path)
    assert hydra.utils.instantiate(cfg.evaluator) is not None


@pytest.mark.parametrize("option", _options("stage") + _options("codebook") + _options("probe"))
def test_remaining_groups_compose(option, tmp_path):
    group = next(g for g in ("stage", "codebook", "probe") if (CONF / g / f"{option}.yaml").exists())
    override = {"stage": f"stage={option}", "codebook": f"codebook@model.geometric_codebook={option}",
                "probe": f"+probe={option}"}[group]
    extra = ["model=vla"] if option == "stage2" else []  # stage 2 trains the VLA (stage-1 models read stage 1's keys)
    cfg = compose_config([override, *extra], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)


@pytest.mark.parametrize("node,group,option", [("transformer", "transformer", o) for o in _options("transformer")]
                         + [("visual_decoder", "decoder/visual", o) for o in _options("decoder/visual")])
def test_model_part_options_build_a_model(node, group, option, tmp_path):
    cfg = compose_config([f"{group}@model.{node}={option}"], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)  # `..` in the option is the model node
    model = hydra.utils.instantiate(cfg.model)
    assert isinstance(getattr(model, node), torch.nn.Module)


@pytest.mark.parametrize("option", _options("hydra/launcher"))
def test_launcher_options_compose(option, tmp_path):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import gala_exp.config  # noqa: F401  (registers the structured-config schemas conf/ names)

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[f"hydra/launcher={option}"], return_hydra_config=True)
    GlobalHydra.instance().clear()
    assert "submitit" in cfg.hydra.launcher._target_
