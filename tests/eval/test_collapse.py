"""The stage-1 collapse checks on hand-written diagnostics: which pass, which fail, and the bad inputs."""

from __future__ import annotations

import json
import logging
import math
from types import SimpleNamespace

import pytest
import torch

from gala_exp.callbacks import CollapseChecks
from gala_exp.eval.collapse import collapse_checks, format_checks, main


def _gala(**over):
    m = {"val/visual_pred": 0.019, "val/visual_copy": 0.032, "val/visual_shuffled": 0.0192,
         "val/chamfer_pred": 0.019, "val/chamfer_copy": 0.039, "val/chamfer_shuffled": 0.038,
         "val/codebook/visual/perplexity": 1.0, "val/codebook/geometric/perplexity": 5.8, "val/loss": 0.1}
    m.update(over)
    return m


def test_each_criterion_against_its_threshold():
    checks = {c.name: c for c in collapse_checks(_gala())}
    assert set(checks) == {"visual: pred < copy", "visual: pred < shuffled", "chamfer: pred < copy",
                           "chamfer: pred < shuffled", "visual perplexity", "geometric perplexity"}
    assert checks["visual: pred < copy"].passed and checks["chamfer: pred < shuffled"].passed
    # 0.019 vs 0.0192: 1% below shuffled, not the 5% "clearly below"
    assert not checks["visual: pred < shuffled"].passed
    assert math.isclose(checks["visual: pred < shuffled"].threshold, 0.95 * 0.0192)
    # the printed line names the reference and the margin, not only the bound (0.019 / 0.0192 - 1 = -1.0%)
    assert str(checks["visual: pred < shuffled"]) == "FAIL  visual: pred < shuffled: 0.019 < 0.95 x 0.0192 (-1.0%)"
    assert str(checks["geometric perplexity"]) == "PASS  geometric perplexity: 5.8 >= 2"
    assert not checks["visual perplexity"].passed and checks["geometric perplexity"].passed
    # the margin is a parameter: with none, 1% below is below
    assert {c.name: c.passed for c in collapse_checks(_gala(), margin=0.0)}["visual: pred < shuffled"]


def test_a_model_without_a_branch_gets_no_checks_for_it():
    wo_pc = {k: v for k, v in _gala().items() if "chamfer" not in k and "geometric" not in k}
    names = [c.name for c in collapse_checks(wo_pc)]
    assert names == ["visual: pred < copy", "visual: pred < shuffled", "visual perplexity"]
    metis = {"val/keypoints_pred": 1.0, "val/keypoints_copy": 2.0, "val/keypoints_shuffled": 2.0}
    assert [c.passed for c in collapse_checks(metis)] == [True, True]


def test_no_diagnostics_or_non_finite_values_are_errors():
    with pytest.raises(ValueError, match="no collapse diagnostics"):
        collapse_checks({"val/loss": 1.0})
    with pytest.raises(ValueError, match="val/visual_pred is nan"):
        collapse_checks(_gala(**{"val/visual_pred": float("nan")}))
    with pytest.raises(ValueError, match="margin"):
        collapse_checks(_gala(), margin=1.5)


def test_cli_exit_status_follows_the_checks(tmp_path, capsys):
    good = tmp_path / "good"
    good.mkdir()
    passing = _gala(**{"val/visual_pred": 0.010, "val/codebook/visual/perplexity": 6.0})
    (good / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": passing}))
    assert main([str(good)]) == 0
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"metrics": _gala()}))
    assert main([str(good), str(bad)]) == 1
    out = capsys.readouterr().out
    assert "FAIL  visual: pred < shuffled" in out and "PASS  chamfer: pred < copy" in out
    with pytest.raises(FileNotFoundError, match="metrics.json"):
        main([str(tmp_path / "missing")])
    # --help prints the usage (it is no run directory); no argument is a usage error
    with pytest.raises(SystemExit) as help_exit:
        main(["--help"])
    assert help_exit.value.code == 0 and "RUN" in capsys.readouterr().out
    with pytest.raises(SystemExit) as empty:
        main([])
    assert empty.value.code == 2


def test_the_callback_logs_the_checks_at_the_end_of_fit(caplog):
    """Stage 1's post-fit checks (conf/stage/stage1.yaml's callbacks): judged from the run's val/ metrics as Lightning
    holds them (tensors), logged as the table `python -m gala_exp.eval.collapse` prints."""
    logged = {k: torch.tensor(v) for k, v in _gala().items()} | {"train/loss": torch.tensor(2.0)}
    with caplog.at_level(logging.INFO, logger="gala_exp.callbacks"):
        CollapseChecks().on_fit_end(SimpleNamespace(callback_metrics=logged), None)
    expected = format_checks(collapse_checks({k: float(v) for k, v in logged.items() if k.startswith("val/")}))
    assert caplog.messages == [expected]
    assert expected.startswith("latent checks (") and "FAIL  visual: pred < shuffled" in expected
    caplog.clear()
    with caplog.at_level(logging.INFO, logger="gala_exp.callbacks"):  # no validation ran: say so, judge nothing
        CollapseChecks().on_fit_end(SimpleNamespace(callback_metrics={"train/loss": torch.tensor(2.0)}), None)
    (message,) = caplog.messages
    assert message.startswith("latent checks skipped: ")

