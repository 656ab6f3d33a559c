"""Session-scoped datasets for the data tests (and for anyone reusing them, e.g. DataModule tests).

The factories live in tests/fixtures/dataset_factories.py; pytest puts tests/ on sys.path because tests/conftest.py
is a rootdir conftest without __init__.py ("prepend" import mode), so `fixtures.dataset_factories` imports.
Tests that damage a dataset copy it first (`copy_dataset`): these roots are shared by the whole session.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from fixtures.dataset_factories import make_droid_v30, make_gr1_v20, make_human_v30, shared_dir


@pytest.fixture(scope="session")
def shared() -> Path:
    return shared_dir()


@pytest.fixture(scope="session")
def gr1_v20(tmp_path_factory):
    """GR00T v2.0 GR1 dataset: 3 episodes x 24 frames, 32x32 ego_view (+ a 32x52 egoview), 20 fps."""
    return make_gr1_v20(tmp_path_factory.mktemp("gr1_v20") / "ds")


@pytest.fixture(scope="session")
def gr1_v21(tmp_path_factory):
    """The same schema as v2.1 (meta/episodes_stats.jsonl, no stats.json)."""
    return make_gr1_v20(tmp_path_factory.mktemp("gr1_v21") / "ds", episodes=2, version="v2.1", seed=1)


@pytest.fixture(scope="session")
def droid_v30(tmp_path_factory):
    """DROID v3.0 dataset: 3 episodes of 20-22 frames, three 36x64 cameras, 15 fps, one file per kind."""
    return make_droid_v30(tmp_path_factory.mktemp("droid_v30") / "ds")


@pytest.fixture(scope="session")
def human_v30(tmp_path_factory):
    """Human-hand v3.0 video dataset (2 episodes x 20 frames, 32x32, 30 fps) with its hand sidecar."""
    return make_human_v30(tmp_path_factory.mktemp("human_v30") / "ds")


@pytest.fixture
def copy_dataset(tmp_path):
    """copy_dataset(ds) -> a private copy of a session dataset's folder, safe to damage."""

    def copy(ds) -> Path:
        dst = tmp_path / Path(ds).name
        shutil.copytree(Path(ds), dst)
        return dst

    return copy
