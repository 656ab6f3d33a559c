"""gala_exp.tasks.main: dispatch to the task, metrics.json on success and on failure (gala_exp.tasks.runs)."""

import ast
import json

import pytest

from gala_exp import tasks
from gala_exp.provenance import git_sha
from gala_exp.tasks.runs import resolve_ckpt_path, write_metrics
from gala_testing import REPO


def ok_task(cfg):
    return {"loss": 0.5, "n": 3}, "/some/ckpt"


def failing_task(cfg):
    raise RuntimeError("boom at step 3")


def test_main_writes_metrics_json(cfg_factory, tmp_path):
    cfg = cfg_factory()
    cfg.task = {"_target_": "test_train_main.ok_task", "_partial_": True}
    metrics = tasks.main(cfg)
    assert metrics == {"loss": 0.5, "n": 3}
    record = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert record["status"] == "ok"
    assert record["metrics"] == {"loss": 0.5, "n": 3}
    assert record["seed"] == 42
    assert record["checkpoint"] == "/some/ckpt"
    assert "git_sha" in record and "overrides" in record


def test_the_record_names_the_code_the_run_started_from(cfg_factory, tmp_path, monkeypatch):
    """A checkout committed to (or edited) while a run trains must not relabel the run: the sha is taken before
    the task starts."""
    shas = iter(["a" * 40, "b" * 40])
    monkeypatch.setattr(tasks, "git_sha", lambda *a, **k: next(shas))
    monkeypatch.setattr("gala_exp.tasks.runs.git_sha", lambda *a, **k: "c" * 40)
    cfg = cfg_factory()
    cfg.task = {"_target_": "test_train_main.ok_task", "_partial_": True}
    tasks.main(cfg)
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["git_sha"] == "a" * 40


def test_failed_task_is_recorded_then_raised(cfg_factory, tmp_path):
    cfg = cfg_factory(["seed=43"])
    cfg.task = {"_target_": "test_train_main.failing_task", "_partial_": True}
    with pytest.raises(RuntimeError, match="boom"):
        tasks.main(cfg)
    record = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert record["status"] == "failed"
    assert record["seed"] == 43
    assert "boom at step 3" in record["error"]


def test_non_finite_metrics_stay_visible(cfg_factory, tmp_path):
    cfg = cfg_factory()
    path = write_metrics(tmp_path / "m", {"a": float("nan"), "b": 1.0}, cfg)
    record = json.loads(path.read_text())  # valid JSON despite the NaN
    assert record["metrics"] == {"a": "nan", "b": 1.0}


def test_resolve_ckpt_path(tmp_path):
    assert resolve_ckpt_path(None, tmp_path) is None
    assert resolve_ckpt_path("last", tmp_path) is None  # nothing saved yet: start fresh
    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "last.ckpt").write_bytes(b"x")
    assert resolve_ckpt_path("last", tmp_path).endswith("last.ckpt")
    with pytest.raises(FileNotFoundError, match="nope.ckpt"):
        resolve_ckpt_path(str(tmp_path / "nope.ckpt"), tmp_path)


def test_git_sha_marks_dirty_only_for_the_given_paths(tmp_path):
    import subprocess

    def git(*args):
        subprocess.run(["git", *args], cwd=tmp_path, check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "src").mkdir()
    (tmp_path / "zoo").mkdir()
    (tmp_path / "src" / "a.py").write_text("x = 1\n")
    (tmp_path / "zoo" / "card.yaml").write_text("v: 1\n")
    git("add", "-A")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=tmp_path, capture_output=True, text=True,
                          check=True).stdout.strip()
    assert git_sha(tmp_path) == head
    (tmp_path / "zoo" / "card.yaml").write_text("v: 2\n")  # a freshly published entry
    assert git_sha(tmp_path) == head + "-dirty"
    assert git_sha(tmp_path, paths=["src"]) == head
    (tmp_path / "src" / "a.py").write_text("x = 2\n")  # the code itself
    assert git_sha(tmp_path, paths=["src"]) == head + "-dirty"
    assert git_sha(tmp_path / "src" / "..", paths=["src", "missing_dir"]) == head + "-dirty"


@pytest.mark.parametrize("callbacks", ["default", "none"])
def test_stage1_chooses_its_post_fit_checks_and_fit_runs_them(cfg_factory, callbacks):
    """The collapse checks are stage 1's callback (stage.callbacks), added to the run's own callbacks group."""
    from gala_exp.callbacks import CollapseChecks
    from gala_exp.tasks.fit import build

    cfg = cfg_factory([f"callbacks={callbacks}", "logger=none"])
    assert cfg.stage.callbacks.collapse_checks._target_ == "gala_exp.callbacks.CollapseChecks"
    _, _, kept, _, trainer = build(cfg)
    assert [type(c) for c in trainer.callbacks if isinstance(c, CollapseChecks)] == [CollapseChecks]
    assert sum(isinstance(c, CollapseChecks) for c in kept) == 1


def _package_imports(path) -> set[str]:
    """Every gala_exp module a source file imports, at module level or inside a function."""
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("gala_exp"))
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("gala_exp"):
            out.update([node.module, *(f"{node.module}.{a.name}" for a in node.names)])
    return out


def test_tasks_are_the_top_layer():
    """Nothing outside gala_exp/tasks imports a task: the tasks import everything below them, never the reverse."""
    src = REPO / "src" / "gala_exp"
    upward = {str(p.relative_to(src)): sorted(m for m in _package_imports(p) if m.startswith("gala_exp.tasks"))
              for p in src.rglob("*.py") if "tasks" not in p.relative_to(src).parts}
    assert {k: v for k, v in upward.items() if v} == {}
    assert not (src / "train.py").exists() and not (src / "zoo.py").exists()  # moved, no shims left behind

