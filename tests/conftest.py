"""Shared fixtures: the real Hydra config with outputs under tmp_path (STYLE.md, lightning-hydra-template)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gala_testing import compose_config  # also sets the environment every test relies on (GALA_ROOT, MUJOCO_GL, ...)

#: the session-scoped LeRobot datasets (tests/fixtures/datasets.py) for every test folder
pytest_plugins = ["fixtures.datasets"]


@pytest.fixture(autouse=True)
def _each_test_is_its_own_process_for_provenance():
    """``gala_exp.tasks.main`` remembers the commit its process's first run started from (a multirun's later jobs
    run that code): each test starts as a fresh process would."""
    import gala_exp.tasks as tasks

    tasks._PROCESS_SHA = None
    yield
    tasks._PROCESS_SHA = None


@pytest.fixture(scope="module")
def one_thread():
    """Single-threaded torch for a module of small-model tests, restored afterwards: on a shared 2-core machine two
    intra-op threads spin on each other (measured 2-6 s per training step instead of 0.15 s with one).
    `GALA_TEST_THREADS=2` runs them with two (the robustness sweep: other thread counts reduce in another order)."""
    import os

    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(int(os.environ.get("GALA_TEST_THREADS", "1")))  # scripts/robustness_sweep.py sets 2
    yield
    torch.set_num_threads(n)


@pytest.fixture
def cfg_factory(tmp_path):
    """`cfg_factory(["model=metis", ...])` -> a composed DictConfig writing only under tmp_path."""

    def make(overrides=(), **kw):
        return compose_config(overrides, tmp_path=tmp_path, **kw)

    return make


@pytest.fixture(scope="session")
def tiny_data_dir(tmp_path_factory) -> Path:
    """A data dir holding a tiny mini corpus (`mini/`, 4 episodes per source), built once per test session.

    Pass it as `paths.data_dir` with `data.mini_scale=tiny`, so `data=mini` finds a complete corpus of that size.
    """
    from gala_exp.synth.mini.corpus import ensure_corpus

    data_dir = tmp_path_factory.mktemp("data")
    ensure_corpus(data_dir / "mini", seed=0, scale="tiny", progress=False)
    return data_dir
