"""scripts/robustness_sweep.py can fail: a crashed pytest run, a failure in any combination and a test skipped in
every combination each fail the sweep; its list names tests that exist, tests/zoo and the visual overfit among
them."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def sweep():
    spec = importlib.util.spec_from_file_location("robustness_sweep", REPO / "scripts" / "robustness_sweep.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _r(failed=False, skipped=False):
    return {"failed": failed, "skipped": skipped, "margins": {}}


def test_the_summary_fails_on_failures_and_on_tests_skipped_everywhere(sweep):
    runs = {"a": {"t::ok": _r(), "t::flaky": _r(), "t::never": _r(skipped=True), "t::once": _r(skipped=True)},
            "b": {"t::ok": _r(), "t::flaky": _r(failed=True), "t::never": _r(skipped=True), "t::once": _r()}}
    summary, failed = sweep.summarise(runs)
    assert {t: s["status"] for t, s in summary.items()} == {
        "t::ok": "ok", "t::flaky": "FAIL b", "t::never": "FAIL skipped everywhere", "t::once": "ok"}
    assert failed == 2
    assert sweep.summarise({"a": {"t::ok": _r()}})[1] == 0


def test_a_crashed_run_counts_as_a_failure(sweep, tmp_path):
    crash = tmp_path / "test_crash.py"
    crash.write_text("import os\n\ndef test_dies():\n    os._exit(3)\n")
    fine = tmp_path / "test_fine.py"
    fine.write_text("def test_passes():\n    assert True\n")
    out = tmp_path / "out"
    out.mkdir()
    results = sweep.run_combo("default", 1, [str(crash)], [], out)
    assert list(results) == [sweep.CRASH] and results[sweep.CRASH]["returncode"] == 3
    assert sweep.summarise({"default/1t": results})[1] == 1
    ok = sweep.run_combo("default", 1, [str(fine)], [], out)
    assert [r["failed"] for r in ok.values()] == [False] and len(ok) == 1


def test_the_list_names_existing_tests_including_the_zoo_and_the_visual_overfit(sweep):
    assert "tests/zoo" in sweep.TESTS
    assert any("visual_latent" in t and "overfit" in t for t in sweep.TESTS)
    for entry in sweep.TESTS:
        path, _, name = entry.partition("::")
        assert (REPO / path).exists(), entry
        if name:
            assert re.search(rf"^def {re.escape(name)}\(", (REPO / path).read_text(), re.MULTILINE), entry
