"""`experiment=stage1` end to end on a tiny mini corpus: every model trains, validates, checkpoints, writes
metrics.json and the reconstruction picture; runs resume from `last`; a non-finite loss stops the run cleanly."""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import numpy as np
import pytest
import pytorch_lightning as pl
import torch
from PIL import Image

from gala_testing import compose_config
from gala_exp import tasks

MODELS = ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"]
VISUAL = {"gala", "gala_wo_pc", "metis", "native_kinematics"}  # OPFA has no visual latent of its own (App. B)
POINT_DIAGNOSTICS = {"gala"}  # prediction vs copy vs shuffled for the goal cloud


def tiny_overrides(data_dir: Path, *extra: str, model: str = "gala") -> list[str]:
    small = [] if model == "opfa" else ["model.transformer.depth=1"]  # OPFA has no spatio-temporal transformer
    return ["experiment=stage1", f"model={model}", f"paths.data_dir={data_dir}", "data.mini_scale=tiny",
            "data.batch_size=4", "data.num_workers=0", "data.num_points=64", "data.image_size=[48,48]",
            "torch_threads=1", "trainer.max_steps=4", "trainer.val_check_interval=2", "trainer.limit_val_batches=1",
            "callbacks.model_checkpoint.every_n_train_steps=2", *small, *extra]


class StepRecorder(pl.Callback):
    """Records the global step of every training batch this run executes (to see where a resume starts)."""

    def __init__(self, path: str) -> None:
        self.path = Path(path)

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        with self.path.open("a") as f:
            f.write(f"{trainer.global_step}\n")


class PoisonPoints(pl.Callback):
    """Turns the point clouds of the batch at `step` into NaN, as a corrupt sample would."""

    def __init__(self, step: int) -> None:
        self.step = step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:
        if trainer.global_step == self.step:
            batch["points"].fill_(float("nan"))


@pytest.mark.parametrize("model", MODELS)
def test_each_model_trains_validates_checkpoints(model, tiny_data_dir, tmp_path):
    cfg = compose_config(tiny_overrides(tiny_data_dir, model=model), tmp_path=tmp_path)
    tasks.main(cfg)
    out = Path(cfg.paths.output_dir)
    record = json.loads((out / "metrics.json").read_text())
    assert record["status"] == "ok" and record["seed"] == 42
    m = record["metrics"]
    assert m["global_step"] == 4
    assert np.isfinite(m["val/loss"])
    for book in (["visual"] if model in VISUAL else []) + ([] if model == "gala_wo_pc" else ["geometric"]):
        for stat in ("perplexity", "used_codes", "dead_codes"):
            assert f"val/codebook/{book}/{stat}" in m, (book, stat, sorted(m))
    if model in VISUAL:
        assert {"val/visual_pred", "val/visual_copy", "val/visual_shuffled"} <= set(m)
    if model in POINT_DIAGNOSTICS:
        assert {"val/chamfer_pred", "val/chamfer_copy", "val/chamfer_shuffled"} <= set(m)
    # the checkpoint Lightning wrote loads strictly into a freshly built model
    ckpt = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert ckpt["global_step"] == 4
    hydra.utils.instantiate(cfg.model).load_state_dict(ckpt["state_dict"], strict=True)
    img = np.asarray(Image.open(out / "recon.png").convert("L"))
    assert img.std() > 5  # a drawn figure, not a blank canvas
    assert (out / "csv" / "metrics.csv").exists()


def test_resume_from_last_continues_from_its_step(tiny_data_dir, tmp_path):
    steps = tmp_path / "steps.txt"
    rec = [f"+callbacks.recorder._target_={__name__}.StepRecorder", f"+callbacks.recorder.path={steps}"]
    cfg = compose_config(tiny_overrides(tiny_data_dir, *rec), tmp_path=tmp_path)
    tasks.main(cfg)
    first = [int(s) for s in steps.read_text().split()]
    assert first == [0, 1, 2, 3]
    steps.unlink()
    cfg = compose_config(tiny_overrides(tiny_data_dir, *rec, "ckpt_path=last", "trainer.max_steps=6"),
                         tmp_path=tmp_path)  # the same run directory
    metrics = tasks.main(cfg)
    assert [int(s) for s in steps.read_text().split()] == [4, 5]  # continued, not restarted
    assert metrics["global_step"] == 6


def test_non_finite_loss_stops_the_run_naming_term_and_step(tiny_data_dir, tmp_path):
    poison = [f"+callbacks.poison._target_={__name__}.PoisonPoints", "+callbacks.poison.step=3"]
    cfg = compose_config(tiny_overrides(tiny_data_dir, *poison, "trainer.max_steps=6"), tmp_path=tmp_path)
    with pytest.raises(FloatingPointError, match=r"chamfer.*global step 3"):
        tasks.main(cfg)
    out = Path(cfg.paths.output_dir)
    record = json.loads((out / "metrics.json").read_text())
    assert record["status"] == "failed" and "chamfer" in record["error"]
    ckpts = sorted((out / "checkpoints").iterdir())
    assert ckpts and all(p.suffix == ".ckpt" for p in ckpts)  # no temporary or partial files left behind
    for p in ckpts:  # every checkpoint on disk is whole and from before the bad step
        state = torch.load(p, map_location="cpu", weights_only=False)
        assert state["global_step"] <= 3
        assert all(torch.isfinite(t).all() for t in state["state_dict"].values() if t.is_floating_point())


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    """A crash while a checkpoint is being written leaves the previous file intact, never half a file."""
    from lightning_fabric.utilities import cloud_io

    target = tmp_path / "last.ckpt"
    cloud_io._atomic_save({"v": torch.arange(3)}, target)

    class Boom(RuntimeError):
        pass

    real_write = None

    def exploding_write(self, data):
        self.write_partial = real_write(self, data[: len(data) // 2])
        raise Boom("disk full")

    import fsspec.implementations.local as local

    real_write = local.LocalFileOpener.write
    monkeypatch.setattr(local.LocalFileOpener, "write", exploding_write)
    with pytest.raises(Boom):
        cloud_io._atomic_save({"v": torch.arange(1000)}, target)
    monkeypatch.undo()
    assert torch.equal(torch.load(target)["v"], torch.arange(3))


@pytest.mark.slow
def test_ddp_two_cpu_processes_run_stage1(tiny_data_dir, tmp_path):
    """`trainer=ddp` with 2 CPU processes (gloo) through run.py: Lightning re-launches the script for rank 1."""
    import os
    import subprocess
    import sys

    from gala_testing import REPO

    run_dir = tmp_path / "run"
    over = [o for o in tiny_overrides(tiny_data_dir) if not o.startswith("paths.")]
    cmd = [sys.executable, str(REPO / "run.py"), *over, f"paths.data_dir={tiny_data_dir}", "trainer=ddp",
           "trainer.devices=2", f"hydra.run.dir={run_dir}", f"paths.log_dir={tmp_path / 'logs'}"]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    record = json.loads((run_dir / "metrics.json").read_text())
    assert record["status"] == "ok" and record["metrics"]["global_step"] == 4
    ckpt = torch.load(run_dir / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert ckpt["global_step"] == 4
