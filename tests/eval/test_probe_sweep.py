"""A real probe sweep end to end (slow, ~2 min on 2 cores): tiny mini corpus -> two tiny stage-1 checkpoints ->
`experiment=probe_table` (2 methods x 2 seeds) through hydra-submitit-launcher's local executor -> the table;
then the same command again, which must skip every finished job (a crashed sweep resumes)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gala_testing import REPO, compose_config

pytestmark = pytest.mark.slow

METHODS = ("gala", "gala_wo_pc")
SEEDS = (42, 43)


def _run(args, cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "GALA_ROOT": str(REPO), "WANDB_MODE": "offline", "HYDRA_FULL_ERROR": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "run.py"), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"run.py {' '.join(args)} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-6000:]}"
    return proc


def _common(tmp_path: Path) -> list[str]:
    args = [f"paths.data_dir={tmp_path / 'data'}", f"paths.log_dir={tmp_path / 'logs'}", "data.num_workers=0",
            "data.batch_size=4", "data.mini_scale=tiny", "torch_threads=1"]
    cfg = compose_config([], tmp_path=tmp_path)
    if "num_keypoints" not in cfg.data:  # the model configs read it; K = 11 robot/human keypoints (data/clouds.py)
        args.append("model.num_keypoints=11")
    return args


def _build_small_corpus(root: Path) -> None:
    """The tiny mini corpus (4 episodes per source: the probe needs train, val and test episodes, and stage 1
    keeps 2 for validation). Its manifest says `tiny`, and every job below passes data.mini_scale=tiny: a job
    asking for another scale would rebuild the corpus at that scale (the default one: minutes)."""
    from gala_exp.synth.mini import corpus

    corpus.ensure_corpus(root, seed=0, scale="tiny", progress=False, workers=1)


def test_probe_table_sweep_through_submitit_local(tmp_path):
    from gala_exp.eval.tables import aggregate, collect

    _build_small_corpus(tmp_path / "data" / "mini")
    common = _common(tmp_path)
    ckpts = {}
    for method in METHODS:
        _run([f"model={method}", f"task_name=s1_{method}", "trainer.max_steps=2", "trainer.max_epochs=1",
              "logger=none", "~callbacks.lr_monitor", *common], tmp_path)
        (ckpt,) = (tmp_path / "logs" / f"s1_{method}").glob("runs/*/checkpoints/last.ckpt")
        ckpts[method] = ckpt

    sweep_args = ["experiment=probe_table", "hydra/launcher=submitit_local", f"probe.method={','.join(METHODS)}",
                  f"seed={','.join(map(str, SEEDS))}", "probe.max_epochs=3", "probe.batch_size=8",
                  *[f"probe.checkpoints.{m}={p}" for m, p in ckpts.items()], *common]
    _run(sweep_args, tmp_path)

    sweep = tmp_path / "logs" / "probe_table" / "sweep"
    jobs = {f"{m}_seed{s}" for m in METHODS for s in SEEDS}
    assert jobs <= {p.name for p in sweep.iterdir()}  # subdirs keyed by the overrides
    first = {}
    for job in jobs:
        rec = json.loads((sweep / job / "metrics.json").read_text())
        assert rec["status"] == "ok", rec
        m = rec["metrics"]
        for key in ("pos_err_m", "rot_err_deg", "finger_err_rad", "best_val_loss"):
            assert math.isfinite(m[key]) and m[key] >= 0, (job, key, m[key])
        assert m["n_test"] > 0 and 1 <= m["epochs"] <= 3
        assert Path(rec["checkpoint"]).exists()
        first[job] = m
    # the cache is shared: one file per (model, split), whatever the seed
    assert len(list((tmp_path / "logs" / "probe_cache").glob("*.pt"))) == 3 * len(METHODS)

    md = (sweep / "table.md").read_text()  # written by the TableCallback at the end of the multirun
    assert "| GALA | 2 | 0 |" in md and "| GALA w/o PC | 2 | 0 |" in md
    assert (sweep / "table.csv").exists() and (sweep / "table.png").exists()
    rows = aggregate(collect(sweep), metrics=["pos_err_m"])
    assert [r.label for r in rows] == ["GALA", "GALA w/o PC"]
    assert all(r.stats["pos_err_m"][2] == 2 and math.isfinite(r.stats["pos_err_m"][1]) for r in rows)

    # Resume: the same command again computes nothing and keeps every result.
    (sweep / "gala_seed43" / "metrics.json").unlink()  # ... except this job, as if it had been killed
    _run(sweep_args, tmp_path)
    for job in jobs:
        rec = json.loads((sweep / job / "metrics.json").read_text())
        assert rec["status"] == "ok"
        log = (sweep / job / "run.log").read_text()
        skipped = "already holds an ok metrics.json" in log.split("Seed set to")[-1]
        assert skipped == (job != "gala_seed43"), job
        # same seed, same cached embeddings -> the same numbers, recomputed or not
        assert rec["metrics"]["pos_err_m"] == pytest.approx(first[job]["pos_err_m"], rel=1e-6)
