"""Old command-line keys fail before Hydra composes, naming the key that replaced them (gala_exp.config.legacy)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from gala_exp.config.legacy import MOVED_KEYS, MovedOverrideError, check_overrides, new_key_of
from gala_exp.config.schemas import Stage1Recipe
from gala_testing import REPO


@pytest.mark.parametrize("override", ["anti_collapse.cosine_codes=false", "+anti_collapse.cosine_codes=false",
                                      "++anti_collapse.cosine_codes=false", "~anti_collapse.cosine_codes"])
def test_an_old_anti_collapse_override_names_the_recipe_key(override):
    with pytest.raises(MovedOverrideError, match=r"recipe\.cosine_codes") as err:
        check_overrides(["experiment=stage1", override])
    assert "anti_collapse.cosine_codes" in str(err.value) and "recipe=stage1_cpu" in str(err.value)


def test_the_suggested_override_is_the_new_key_with_the_same_value():
    with pytest.raises(MovedOverrideError, match=r"use 'recipe\.visual_encoder_channels=\[32,64\]'"):
        check_overrides(["+anti_collapse.visual_encoder_channels=[32,64]"])
    with pytest.raises(MovedOverrideError, match="'recipe'"):
        check_overrides(["+anti_collapse={cosine_codes:true}"])


def test_every_old_switch_maps_to_a_recipe_key():
    switches = {f.name for f in Stage1Recipe.__dataclass_fields__.values()}
    assert {new_key_of(k) for k in MOVED_KEYS if k != "anti_collapse"} == {f"recipe.{s}" for s in switches}
    assert new_key_of("anti_collapse") == "recipe"


@pytest.mark.parametrize("override", ["experiment=stage1", "recipe.cosine_codes=false", "model=gala", "-m",
                                      "--cfg", "job", "hydra.run.dir=x", "anti_collapse_plot=1", "seed=42"])
def test_current_overrides_pass(override):
    check_overrides([override])
    assert new_key_of(override.split("=")[0]) is None


def test_run_py_exits_naming_the_new_key():
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    proc = subprocess.run([sys.executable, "run.py", "experiment=stage1", "anti_collapse.cosine_codes=false"],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "recipe.cosine_codes" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr
