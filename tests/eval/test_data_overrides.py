"""A model loaded from a checkpoint or a zoo card decides what the data pipeline builds for it: METIS reads the
goal's keypoints in the start frame (`keypoints_in_start`, built only with `data.keypoint_frame=start`), and the
data configs read that from `cfg.model`, which an evaluation or a probe of a zoo entry does not describe. Before
this, `experiment=eval zoo=metis.mini` (and the probe of METIS) composed the default model's "own" frame and the
METIS encoder stopped on the missing key."""

from __future__ import annotations

import hydra
import pytest

from gala_exp.eval.probe import build_datamodule
from gala_exp.models.factory import data_overrides_for


@pytest.mark.parametrize("arch, frame", [("metis", "start"), ("gala", "own"), ("native_kinematics", "own")])
def test_the_loaded_model_sets_the_keypoint_frame(cfg_factory, arch, frame):
    model = hydra.utils.instantiate(cfg_factory(["experiment=stage1", f"model={arch}"]).model)
    cfg = cfg_factory(["experiment=probe"])  # the default model, not the probed one
    assert cfg.data.keypoint_frame == "own"
    assert data_overrides_for(model, cfg.data) == {"keypoint_frame": frame}
    assert build_datamodule(cfg, model).keypoint_frame == frame
    assert data_overrides_for(model, {"num_points": 8}) == {}  # a data config without the key gets nothing
