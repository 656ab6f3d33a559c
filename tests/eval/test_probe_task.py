"""The probe task's bookkeeping and inputs (gala_exp.tasks.probe, gala_exp.eval.probe, gala_exp.sources): which
stage-1 models it probes, how it loads them, and the App. B numbers its config pins."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from torch import nn


# ---------------------------------------------------------------------------------------------------- task
def test_probe_task_checks_its_inputs_before_reusing_a_finished_job(tmp_path):
    """A finished metrics.json alone is not reused: the job must first say what it would compute from (the reuse
    rule itself: tests/eval/test_probe_resume.py; the reuse path in a real sweep: tests/eval/test_probe_sweep.py)."""
    from omegaconf import OmegaConf

    from gala_exp.tasks.probe import probe

    (tmp_path / "metrics.json").write_text(json.dumps(
        {"status": "ok", "metrics": {"pos_err_m": 0.01}, "checkpoint": "/c.ckpt"}))
    cfg = OmegaConf.create({"paths": {"output_dir": str(tmp_path)}, "probe": {"method": "no-such-method"}})
    with pytest.raises(ValueError, match="probe.method"):
        probe(cfg)


def test_stage1_sources():
    from omegaconf import OmegaConf

    from gala_exp.eval.probe import stage1_sources

    table = {"gala": "/g.ckpt", "gala_wo_pc": "zoo:gala_wo_pc.mini", "opfa": "/o.ckpt"}
    cfg = OmegaConf.create({"zoo": None, "probe": {"method": "gala", "stage1_ckpt": None, "checkpoints": table}})
    assert stage1_sources(cfg) == ("/g.ckpt", None)
    cfg.probe.method = "opfa"
    assert stage1_sources(cfg) == ("/o.ckpt", "zoo:gala_wo_pc.mini")
    cfg.zoo = "opfa.mini"
    assert stage1_sources(cfg)[0] == "zoo:opfa.mini"
    cfg.probe.method, cfg.zoo = "metis", None
    with pytest.raises(ValueError, match="probe.checkpoints.metis"):
        stage1_sources(cfg)


def test_load_stage1_rebuilds_from_the_run_config_and_loads_strictly(tmp_path):
    from omegaconf import OmegaConf

    from gala_exp.sources import load_stage1

    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    OmegaConf.save({"model": {"_target_": "torch.nn.Linear", "in_features": 3, "out_features": 2}},
                   run / ".hydra" / "config.yaml")
    ref = nn.Linear(3, 2)
    torch.save({"state_dict": ref.state_dict(), "epoch": 1}, run / "checkpoints" / "last.ckpt")
    model = load_stage1(str(run / "checkpoints" / "last.ckpt"))
    torch.testing.assert_close(model.weight, ref.weight)
    assert not model.training and not any(p.requires_grad for p in model.parameters())
    with pytest.raises(ValueError, match="geometry"):
        load_stage1(str(run / "checkpoints" / "last.ckpt"), expect_geometry="points_shared")
    torch.save({"state_dict": {"weight": ref.weight}}, run / "checkpoints" / "bad.ckpt")
    with pytest.raises(RuntimeError, match="bias"):  # strict: a missing tensor is an error
        load_stage1(str(run / "checkpoints" / "bad.ckpt"))


def test_zoo_source_is_a_clean_call_or_a_clear_error(monkeypatch):
    import importlib.util

    from gala_exp import sources

    if importlib.util.find_spec("gala_exp.zoo") is None:
        with pytest.raises(RuntimeError, match="gala_exp.zoo is not available"):
            sources.load_stage1("zoo:gala.mini")
    else:
        import gala_exp.zoo as zoo

        monkeypatch.setattr(zoo, "load", lambda name: nn.Linear(1, 1) if name == "gala.mini" else None)
        assert isinstance(sources.load_stage1("zoo:gala.mini"), nn.Linear)


# ---------------------------------------------------------------------------------------------------- config
def test_app_b_config_pins_the_paper_numbers(cfg_factory):
    cfg = cfg_factory(["experiment=probe"])
    p = cfg.probe
    assert (p.optim.lr, p.optim.weight_decay, p.batch_size, p.max_epochs, p.patience) == (1e-3, 1e-4, 256, 100, 10)
    assert (p.model.branch_dim, p.model.state_hidden, p.model.head_hidden, p.model.out_dim) == (256, 128, 256, 18)
    assert p.model.dropout == 0.1 and list(p.seeds) == [42, 43, 44]
    es, ck = p.callbacks.early_stopping, p.callbacks.model_checkpoint
    assert (es.monitor, es.mode, es.patience) == ("val/loss", "min", 10)
    assert (ck.monitor, ck.mode, ck.save_top_k) == ("val/loss", "min", 1)
    assert cfg.task._target_ == "gala_exp.tasks.probe.probe"
    from omegaconf import OmegaConf

    raw = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "probe" / "app_b.yaml")
    assert raw.model.state_dim == 21  # App. B's 21-d state (the mini experiment takes the data's width)
