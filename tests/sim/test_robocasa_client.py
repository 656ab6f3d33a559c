"""The light RoboCasa client: its 24 ids match the reference, it runs in a process where torch, hydra, robosuite,
mujoco, pyarrow, PyAV and matplotlib cannot be imported, against a fake `robocasa` that registers the 24 ids with
RoboCasa's observation keys, talks to our server on loopback, and its run becomes App. C's table beside GR00T N1.6's
published column. It was never run against RoboCasa itself."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from gala_exp.policies.base import ConstantPolicy
from gala_exp.eval.robocasa import ROBOCASA_TASKS, RoboCasaEnvFactory, RoboCasaNotInstalled
from gala_exp.policies.server import PolicyServer
from gala_testing import REFERENCE, REPO

HERE = Path(__file__).resolve().parent
TSV = REFERENCE / "robocasa_gr1_tabletop_tasks.tsv"
BLOCKED = ["torch", "hydra", "omegaconf", "pytorch_lightning", "robosuite", "mujoco", "pyarrow", "av", "matplotlib",
           "tqdm", "scipy"]


def test_task_ids_match_the_reference():
    rows = list(csv.DictReader(TSV.open(), delimiter="\t"))
    assert [(r["env_id"], r["group"], float(r["gr00t_n1.6_success_rate"])) for r in rows] == list(ROBOCASA_TASKS)


def test_missing_robocasa_is_one_clear_error():
    with pytest.raises(RoboCasaNotInstalled, match="robocasa-gr1-tabletop-tasks && pip install -e ."):
        RoboCasaEnvFactory()(ROBOCASA_TASKS[0][0])


def test_light_client_against_a_fake_robocasa(tmp_path):
    server = PolicyServer(ConstantPolicy(), port=0)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_ms": 20}, daemon=True)
    thread.start()
    out = tmp_path / "run"
    script = (
        "import sys\n"
        f"for m in {BLOCKED!r}: sys.modules[m] = None  # any import of these raises ImportError\n"
        "from gala_exp.eval.robocasa import main\n"
        f"rc = main(['--out', {str(out)!r}, '--port', '{server.port}', '--episodes', '2', '--max-steps', '48',"
        " '--tasks', 'PnPCanToDrawerClose', 'PosttrainPnPNovelFromPlateToBowlSplitA', '--no-progress'])\n"
        f"bad = [m for m in {BLOCKED!r} if sys.modules.get(m) is not None]\n"
        "assert not bad, bad\n"
        "sys.exit(rc)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO / "src"), str(HERE / "fake_robocasa"), str(HERE)])}
    try:
        proc = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=120)
    finally:
        server.stop()
        thread.join(5)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert '"success_rate_mean"' in proc.stdout
    assert "no plot written" in proc.stderr  # matplotlib blocked: skipped with a warning, not a crash
    rows = {r["task"]: r for r in csv.DictReader((out / "per_task.csv").open())}
    assert set(rows) == {ROBOCASA_TASKS[1][0], ROBOCASA_TASKS[15][0]} and all(r["n"] == "2" for r in rows.values())
    assert rows[ROBOCASA_TASKS[1][0]]["reference_success_rate"] == "0.13"
    assert server.stats["errors"] == 0 and server.stats["requests"] > 4  # the renamed ego view passed validation

    from gala_exp.eval.tables import main as tables_main

    assert tables_main(["--robocasa", str(out)]) == 0
    md = (out / "robocasa_table.md").read_text()
    assert "| PnPCanToDrawerClose | container_closing |" in md and "0.130 |" in md
    assert "**0.476** (24 tasks)" in md  # GR00T N1.6's published mean over the 24 tasks
