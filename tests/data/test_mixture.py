"""Mixture specs and weights, and Table VIII as printed in the appendix."""

import numpy as np
import pytest
from omegaconf import OmegaConf

from gala_exp.data.mixture import (
    TABLE_VIII,
    TABLE_VIII_EMBODIMENTS,
    TABLE_VIII_TOTAL_FRAMES,
    Mixture,
    SourceSpec,
)

# Table VIII retyped from the paper's appendix, independently of the module's constant.
PAPER_ROWS = [
    ("DROID", "Gripper", 27044326),
    ("EgoDex", "Human hand", 15649158),
    ("HOI4D", "Human hand", 891600),
    ("RoboCasa-GR1", "RoboCasa hand", 5820277),
    ("V2R-Robot", "XHand", 987915),
    ("V2R-Human", "Human hand", 231727),
]
PAPER_TOTAL = 50625003


def test_table_viii_matches_the_paper():
    assert [tuple(r) for r in TABLE_VIII] == PAPER_ROWS
    assert sum(r.frames for r in TABLE_VIII) == PAPER_TOTAL == TABLE_VIII_TOTAL_FRAMES
    assert set(TABLE_VIII_EMBODIMENTS) == {r[0] for r in PAPER_ROWS}


def test_table_viii_frame_weights_are_the_frame_shares():
    mix = Mixture.table_viii()
    assert mix.names == tuple(r[0] for r in PAPER_ROWS)
    for name, _, frames in PAPER_ROWS:
        assert mix.weight_of(name) == pytest.approx(frames / PAPER_TOTAL, rel=1e-12)
    assert mix.weight_of("DROID") == pytest.approx(0.534209, abs=1e-6)  # 27,044,326 / 50,625,003
    assert mix.weight_of("V2R-Human") == pytest.approx(0.004577, abs=1e-6)
    assert mix["EgoDex"].embodiment == "human_hand" and mix["DROID"].embodiment == "robotiq_2f85"
    assert np.allclose(Mixture.table_viii(weighting="uniform").weights, 1 / 6)
    with pytest.raises(KeyError, match="Bridge"):
        Mixture.table_viii(roots={"Bridge": "/x"})


def test_weightings():
    specs = [SourceSpec("a", "human_hand", frames=300, weight=1.0), SourceSpec("b", "xhand", frames=100, weight=3.0)]
    assert Mixture(specs, "frames").weights.tolist() == [0.75, 0.25]
    assert Mixture(specs, "uniform").weights.tolist() == [0.5, 0.5]
    assert Mixture(specs, "explicit").weights.tolist() == [0.25, 0.75]
    with pytest.raises(ValueError, match="unknown weighting 'by_size'"):
        Mixture(specs, "by_size")
    with pytest.raises(ValueError, match="duplicate source names \\['a'\\]"):
        Mixture([specs[0], specs[0]])
    with pytest.raises(ValueError, match="zero total"):
        Mixture([SourceSpec("a", "human_hand", weight=0.0)], "explicit")
    with pytest.raises(ValueError, match="'frames' for sources \\['c'\\]"):
        Mixture([specs[0], SourceSpec("c", "inspire")], "frames")
    with pytest.raises(ValueError, match="weight"):
        SourceSpec("a", "human_hand", weight=-1.0)
    with pytest.raises(ValueError, match="frames"):
        SourceSpec("a", "human_hand", frames=-3)
    with pytest.raises(ValueError, match="no sources"):
        Mixture([])


def test_source_spec_validation():
    spec = SourceSpec("droid", "robotiq_2f85", root="/nonexistent/droid",
                      cameras={"observation.images.exterior_1_left": 0, "observation.images.wrist_left": 1},
                      version="v3.0", state_key="observation.state")
    assert not spec.present
    with pytest.raises(ValueError, match="share view slots \\[0\\]"):
        SourceSpec("d", "robotiq_2f85", cameras={"cam_a": 0, "cam_b": 0})
    with pytest.raises(ValueError, match="view slot"):
        SourceSpec("d", "robotiq_2f85", cameras={"cam_a": -1})
    with pytest.raises(ValueError, match="version"):
        SourceSpec("d", "robotiq_2f85", version="v1.6")
    with pytest.raises(ValueError, match="embodiment"):
        SourceSpec("d", "")
    with pytest.raises(ValueError, match="name"):
        SourceSpec("", "xhand")


def test_from_config_accepts_lists_mappings_and_omegaconf(tmp_path):
    (tmp_path / "gr1").mkdir()
    cfg = [
        {"name": "gr1", "root": str(tmp_path / "gr1"), "embodiment": "gr1_fourier", "frames": 600,
         "cameras": {"observation.images.ego_view": 0}, "version": "v2.0"},
        {"name": "v2r_robot", "root": None, "embodiment": "xhand", "frames": 200},
    ]
    for form in (cfg, OmegaConf.create(cfg), OmegaConf.create({c["name"]: {k: v for k, v in c.items() if k != "name"}
                                                               for c in cfg})):
        mix = Mixture.from_config(form, weighting="frames")
        assert mix.names == ("gr1", "v2r_robot")
        assert mix.weights.tolist() == [0.75, 0.25]
        assert mix["gr1"].cameras == {"observation.images.ego_view": 0}
        assert isinstance(mix["gr1"].cameras, dict)
    present, absent = mix.available()
    assert present.names == ("gr1",) and absent == ("v2r_robot",) and present.weights.tolist() == [1.0]
    with pytest.raises(ValueError, match="unknown keys \\['weigth'\\]"):
        Mixture.from_config([{"name": "a", "embodiment": "xhand", "weigth": 1.0}])
    with pytest.raises(ValueError, match="missing 'embodiment'"):
        Mixture.from_config([{"name": "a"}])
    with pytest.raises(ValueError, match="none of the sources"):
        Mixture.from_config([{"name": "a", "embodiment": "xhand", "frames": 1}]).available()


def test_subset_and_with_frames():
    mix = Mixture.table_viii()
    sub = mix.subset(["HOI4D", "V2R-Human"])
    assert sub.weights.tolist() == pytest.approx([891600 / 1123327, 231727 / 1123327])
    counted = sub.with_frames({"HOI4D": 100})
    assert counted.weights.tolist() == pytest.approx([100 / 231827, 231727 / 231827])
    with pytest.raises(KeyError, match="Bridge"):
        mix.subset(["Bridge"])
