"""conf/model: one shared base (model/base.yaml), the geometric stream as a group (model/geometry/, the ablation
axis) and a short delta per method; `model=<method>` and `model/geometry=<variant>` compose."""

from __future__ import annotations

import hydra
import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from gala_testing import CONF, compose_config

GEOMETRY_OF = {"gala": "PointsSharedGeometry", "gala_wo_pc": "NoGeometry", "opfa": "OPFAGeometry",
               "metis": "HandMotionGeometry", "native_kinematics": "NativeGeometry"}
GEOMETRIES = sorted(p.stem for p in (CONF / "model" / "geometry").glob("*.yaml"))


def test_the_geometry_group_is_the_ablation_axis():
    assert GEOMETRIES == ["hand_motion", "native", "none", "opfa", "points_shared"]
    for option in GEOMETRIES:
        node = OmegaConf.load(CONF / "model" / "geometry" / f"{option}.yaml")
        assert node._target_.startswith("gala_exp.models.latent_action.geometry_variants.") and node._partial_


@pytest.mark.parametrize("method", sorted(GEOMETRY_OF))
def test_each_method_is_a_short_delta_on_the_base(method, tmp_path):
    text = (CONF / "model" / f"{method}.yaml").read_text()
    assert "\n  - base " in text and "override geometry:" in text
    assert "\n_target_:" not in text and "${" not in text  # the shared nodes and interpolations live in the base
    cfg = compose_config([f"model={method}"], tmp_path=tmp_path)
    assert cfg.model.geometry._target_.endswith("." + GEOMETRY_OF[method])


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_the_geometry_swaps_on_the_command_line(geometry, tmp_path):
    cfg = compose_config(["model=gala", f"model/geometry={geometry}"], tmp_path=tmp_path)
    option = OmegaConf.load(CONF / "model" / "geometry" / f"{geometry}.yaml")
    assert set(cfg.model.geometry) == set(option) and cfg.model.geometry._target_ == option._target_
    assert cfg.model.point_encoder is not None  # the rest of model=gala stays


def test_gala_with_the_visual_only_geometry_builds(tmp_path):
    cfg = compose_config(["model=gala", "model/geometry=none", "model.point_encoder=null",
                          "model.geometric_codebook=null"], tmp_path=tmp_path)
    model = hydra.utils.instantiate(cfg.model)
    assert model.geometry.name == "none"


def test_the_base_alone_asks_for_a_geometry(tmp_path):
    with pytest.raises(ConfigCompositionException, match="model/geometry"):
        compose_config(["model=base"], tmp_path=tmp_path)
