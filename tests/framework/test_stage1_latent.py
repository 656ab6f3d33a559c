"""Slow (~9 min on 2 cores): the default `python run.py experiment=stage1` run, then the stage-1 latent
thresholds on its validation diagnostics (gala_exp.eval.collapse): pred at least 5% below copy-the-start and below
shuffled codes, codebook perplexity >= 3 of 16 (visual) and >= 2 of 8 (geometric).

`python -m pytest tests/framework/test_stage1_latent.py -m slow`. It uses the mini corpus under data/mini (built
on first use, ~2 min)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gala_testing import REPO, compose_config
from gala_exp.eval.collapse import collapse_checks, format_checks

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def default_run(tmp_path_factory) -> dict:
    logs = tmp_path_factory.mktemp("stage1_default")
    env = {**os.environ, "GALA_ROOT": str(REPO), "HYDRA_FULL_ERROR": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "run.py"), "experiment=stage1", f"paths.log_dir={logs}",
                           "trainer.enable_progress_bar=false"], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=1800)
    assert proc.returncode == 0, proc.stderr[-6000:]
    (metrics,) = logs.glob("stage1/runs/*/metrics.json")
    record = json.loads(metrics.read_text())
    steps = compose_config(["experiment=stage1"], tmp_path=logs).trainer.max_steps
    assert record["status"] == "ok" and record["metrics"]["global_step"] == steps
    checks = collapse_checks(record["metrics"])
    print(format_checks(checks))
    return {c.name: c for c in checks}


def test_geometric_latent_carries_the_motion(default_run):
    geometric = {n: c for n, c in default_run.items() if n.startswith(("chamfer", "geometric"))}
    assert set(geometric) == {"chamfer: pred < copy", "chamfer: pred < shuffled", "geometric perplexity"}
    assert all(c.passed for c in geometric.values()), [str(c) for c in geometric.values()]


def test_visual_codebook_is_used(default_run):
    assert default_run["visual perplexity"].passed, str(default_run["visual perplexity"])
    assert default_run["visual: pred < copy"].passed, str(default_run["visual: pred < copy"])


def test_visual_latent_clearly_beats_shuffled_codes(default_run):
    assert default_run["visual: pred < shuffled"].passed, str(default_run["visual: pred < shuffled"])
