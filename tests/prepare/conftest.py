"""Fixtures shared by the converters' tests."""

from __future__ import annotations

import pytest

from gala_exp.synth.releases import write_mano_model


@pytest.fixture(scope="module")
def mano_dir(tmp_path_factory):
    """A folder with MANO-format right and left model files (MANO's fields and shapes; the real files are
    licensed)."""
    d = tmp_path_factory.mktemp("mano")
    write_mano_model(d / "MANO_RIGHT.pkl", side="right", seed=1)
    write_mano_model(d / "MANO_LEFT.pkl", side="left", seed=2)
    return d
