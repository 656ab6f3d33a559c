"""Slow (~9 min on 2 cores each): the default `python run.py experiment=stage1` run and `experiment=stage1_sim` (the
recipe of zoo entry gala.sim: the mini corpus plus the simulator's demonstrations, ~12 min), then the stage-1 latent
thresholds on their validation diagnostics (gala_exp.eval.collapse): pred at least 5% below copy-the-start and
below shuffled codes, codebook perplexity >= 3 of 16 (visual) and >= 2 of 8 (geometric).

`python -m pytest tests/framework/test_stage1_latent.py -m slow`. It uses the mini corpus under data/mini (built
on first use, ~2 min) and, for stage1_sim, the demonstrations under data/sim_demos (`python run.py
experiment=make_sim_demos`; a missing set fails the test rather than skipping it)."""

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


@pytest.fixture(scope="module", params=["stage1", "stage1_sim"])
def default_run(request, tmp_path_factory) -> dict:
    experiment = request.param
    if experiment == "stage1_sim" and not (REPO / "data" / "sim_demos").is_dir():
        pytest.fail(f"experiment=stage1_sim reads {REPO / 'data' / 'sim_demos'}, which does not exist: build it "
                    "with `python run.py experiment=make_sim_demos`, then rerun")
    logs = tmp_path_factory.mktemp(f"{experiment}_default")
    env = {**os.environ, "GALA_ROOT": str(REPO), "HYDRA_FULL_ERROR": "1"}
    proc = subprocess.run([sys.executable, str(REPO / "run.py"), f"experiment={experiment}", f"paths.log_dir={logs}",
                           "trainer.enable_progress_bar=false"], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=2400)
    assert proc.returncode == 0, proc.stderr[-6000:]
    (metrics,) = logs.glob(f"{experiment}/runs/*/metrics.json")
    record = json.loads(metrics.read_text())
    steps = compose_config([f"experiment={experiment}"], tmp_path=logs).trainer.max_steps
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
