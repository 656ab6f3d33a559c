"""The learning curve joins each checkpoint's closed-loop record with the validation of its step, resumes from
evaluations already on disk, and draws both panels."""

from __future__ import annotations

import csv
import json

import pytest

from gala_exp.eval import learning_curve as lc


def fake_run(tmp_path, steps=(500, 1000, 1500), evaluated=(500, 1000)):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    for s in steps:
        (run / "checkpoints" / f"step{s:07d}.ckpt").write_bytes(b"")
    (run / "checkpoints" / "last.ckpt").write_bytes(b"")
    (run / "csv").mkdir()
    with (run / "csv" / "metrics.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["step", "train/loss", "val/denoised_action_mse", "val/baseline_copy_state_mse"])
        for s in steps:
            w.writerow([s - 10, 1.0, "", ""])  # a training row
            w.writerow([s - 1, "", 1.0 / s, 0.25])  # Lightning logs the validation after s steps at s - 1
    for i, s in enumerate(evaluated):
        out = run / "curve" / f"step{s:07d}" / "sim"
        out.mkdir(parents=True)
        per = [{"task": f"gala_sim/T{j}", "n": 10, "successes": i + j, "rate": (i + j) / 10} for j in range(2)]
        out.joinpath("metrics.json").write_text(json.dumps(
            {"metrics": {"success_rate_mean": sum(p["rate"] for p in per) / 2, "episodes": 20}, "per_task": per}))
    return run


def test_rows_join_the_closed_loop_and_the_validation_of_each_step(tmp_path):
    run = fake_run(tmp_path)
    assert list(lc.checkpoints(run)) == [500, 1000, 1500]
    rows = lc.collect(run, evaluate=False)
    assert [r["step"] for r in rows] == [500, 1000, 1500]
    assert rows[0]["success_mean"] == pytest.approx(0.05) and rows[1]["success_mean"] == pytest.approx(0.15)
    assert "success_mean" not in rows[2]  # not evaluated (and evaluate=False runs nothing)
    assert [r["val/denoised_action_mse"] for r in rows] == pytest.approx([1 / 500, 1 / 1000, 1 / 1500])
    lc.plot(rows, run / "learning_curve.png", title="t")
    lc.write_csv(rows, run / "learning_curve.csv")
    assert (run / "learning_curve.png").stat().st_size > 10_000
    table = list(csv.DictReader((run / "learning_curve.csv").open()))
    assert table[1]["success/T1"] == "0.2" and table[2]["success_mean"] == ""


def test_asking_for_a_step_without_a_checkpoint_is_an_error(tmp_path):
    run = fake_run(tmp_path)
    with pytest.raises(FileNotFoundError, match="no checkpoint for steps \\[700\\]"):
        lc.collect(run, [500, 700], evaluate=False)
