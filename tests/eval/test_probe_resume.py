"""A probe job's resume rule (gala_exp.eval.probe.resumable): a finished result is reused only when it was
computed from the same inputs."""

from __future__ import annotations

import json


def test_a_probe_job_resumes_only_from_a_result_of_the_same_inputs(tmp_path):
    from gala_exp.eval.probe import INPUTS_FILE, resumable

    inputs = {"method": "gala", "primary": "ab12", "partner": None, "data": "cd34", "probe": "ef56", "seed": 42}
    assert resumable(tmp_path, inputs) is None  # nothing there
    (tmp_path / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": {"pos_err_m": 0.06}}))
    assert resumable(tmp_path, inputs) is None  # a result whose inputs were never recorded (an older run)
    (tmp_path / INPUTS_FILE).write_text(json.dumps(inputs))
    assert resumable(tmp_path, inputs)["metrics"] == {"pos_err_m": 0.06}
    assert resumable(tmp_path, {**inputs, "primary": "99ff"}) is None  # the zoo entry was republished since
    assert resumable(tmp_path, {**inputs, "seed": 43}) is None
    (tmp_path / "metrics.json").write_text(json.dumps({"status": "failed", "metrics": {}}))
    assert resumable(tmp_path, inputs) is None  # a failed job is computed again
