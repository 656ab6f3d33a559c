"""Moved modules (gala_exp.moved): old import paths resolve to the new modules with a warning, an old `python -m`
says where the module went, and a zoo card naming an old `_target_` loads strictly without a republish."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import warnings

import pytest
import torch
import yaml

from gala_exp import moved, zoo
from gala_testing import REPO


@pytest.mark.parametrize("old", sorted(moved.MOVED_MODULES))
def test_old_module_paths_import_the_new_modules(old):
    new = moved.MOVED_MODULES[old]
    sys.modules.pop(old, None)
    with pytest.warns(FutureWarning, match=f"{old} moved to {new}"):
        module = importlib.import_module(old)
    assert module is importlib.import_module(new)


def test_old_targets_and_the_dissolved_package():
    assert moved.new_target("gala_exp.eval.sim.policies.RandomPolicy") == "gala_exp.policies.base.RandomPolicy"
    assert moved.new_target("gala_exp.data.mini.corpus.build_corpus") == "gala_exp.synth.mini.corpus.build_corpus"
    assert moved.new_target("gala_exp.data.mini.procedural_hand.ProceduralHand") == (
        "gala_exp.embodiments.procedural_hand.ProceduralHand")  # the longest old prefix wins
    assert moved.new_target("gala_exp.models.latent_action.module.LatentActionModule") is None
    from hydra.utils import get_class

    with warnings.catch_warnings():  # an old `_target_` in a config: Hydra resolves it (warning on first import)
        warnings.simplefilter("ignore", FutureWarning)
        assert get_class("gala_exp.eval.sim.evaluator.SimEvaluator").__module__ == "gala_exp.eval.simulation"


@pytest.mark.parametrize("old", ["gala_exp.eval.sim.robocasa_client", "gala_exp.eval.sim"])
def test_python_m_of_a_moved_module_prints_where_it_went(old):
    out = subprocess.run([sys.executable, "-m", old, "--help"], capture_output=True, text=True, cwd=REPO,
                         env={"PYTHONPATH": str(REPO / "src"), "PATH": "/usr/bin:/bin"}, timeout=60)
    assert out.returncode == 1, out
    assert f"{old} moved" in out.stderr and "gala_exp.eval.robocasa" in out.stderr


def test_a_card_with_a_moved_target_loads_strictly_with_a_warning(tmp_path, monkeypatch):
    for f in (REPO / "zoo").glob("gala.mini.*"):
        shutil.copy(f, tmp_path / f.name)
    card = yaml.safe_load((tmp_path / "gala.mini.yaml").read_text())
    model_node = card["config"]["resolved"]
    assert model_node["_target_"] == "gala_exp.models.latent_action.module.LatentActionModule"
    # a card written when the module lived at an older path
    monkeypatch.setitem(moved.MOVED_MODULES, "gala_exp.models.stage1_module", "gala_exp.models.latent_action.module")
    model_node["_target_"] = "gala_exp.models.stage1_module.LatentActionModule"
    (tmp_path / "gala.mini.yaml").write_text(yaml.safe_dump(card, sort_keys=False))
    with pytest.warns(FutureWarning, match="stage1_module.LatentActionModule moved to gala_exp.models.latent_action"):
        model = zoo.load("gala.mini", zoo_dir=tmp_path)
    reference = zoo.load("gala.mini")
    assert type(model) is type(reference)
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), reference.state_dict().values()))
