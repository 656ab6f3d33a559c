"""The hand-reconstruction sidecar: round trip, float16 precision, NaN handling, schema checks, shape errors."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest

from gala_exp.synth.sample_datasets import HUMAN_CAMERA, octahedron_mesh, synthetic_hand_keypoints
from gala_exp.lerobot.hands import HandSidecar, HandSidecarWriter
from gala_exp.lerobot import open_dataset
from gala_exp.geometry.hand import OPENPOSE_KEYPOINT_NAMES

# Offsets from the wrist below 0.25 m are stored in float16, whose spacing on [0.125, 0.25) is 2**-13: rounding
# error <= 2**-14 m (61 um), plus float32 rounding of the re-added wrist (< 1e-7 m at 0.6 m).
F16_TOL = 2.0**-14 + 1e-7


def _hands(t: int, seed: int = 0):
    """(T, 2, V, 3) vertices and (T, 2, 21, 3) keypoints of two octahedron hands ~0.5 m in front of a camera."""
    rng = np.random.default_rng(seed)
    kp = np.stack([np.stack([synthetic_hand_keypoints(c, s) for s in ("left", "right")])
                   for c in rng.uniform(0.1, 0.8, t)])
    kp = kp + rng.uniform([-0.2, -0.1, 0.4], [0.2, 0.1, 0.6], (t, 2, 1, 3))
    verts, faces = octahedron_mesh(kp)
    return verts.astype(np.float32), kp.astype(np.float32), faces


def test_round_trip_within_float16(tmp_path):
    verts, kp, faces = _hands(12)
    valid = np.ones((12, 2), bool)
    valid[[2, 3], 0] = False
    valid[7, 1] = False
    assert np.abs(verts - kp[:, :, :1]).max() < 0.25  # the regime F16_TOL is derived for
    w = HandSidecarWriter(tmp_path, faces, topology="octahedra21", frame="camera", source="test")
    path = w.write_episode(4, verts, kp, valid)
    assert path == tmp_path / "hands" / "chunk-000" / "episode_000004.npz"

    hs = HandSidecar(tmp_path)
    assert (hs.topology, hs.num_vertices, hs.frame, hs.units) == ("octahedra21", 126, "camera", "m")
    assert hs.keypoint_names == OPENPOSE_KEYPOINT_NAMES and hs.keypoint_names[9] == "middle_mcp"
    np.testing.assert_array_equal(hs.faces, faces)
    ep = hs.episode(4)
    assert ep["vertices"].dtype == np.float32 and ep["vertices"].shape == (12, 2, 126, 3)
    assert ep["keypoints"].shape == (12, 2, 21, 3) and ep["valid"].dtype == bool
    np.testing.assert_array_equal(ep["valid"], valid)
    np.testing.assert_array_equal(ep["keypoints"][valid], kp[valid])  # float32: exact
    err = np.abs(ep["vertices"][valid] - verts[valid]).max()
    assert err <= F16_TOL, err
    assert not ep["vertices"][~valid].any() and not ep["keypoints"][~valid].any()  # invalid hands are zeros
    sub = hs.frames(4, [7, 0, 11])
    for k in ep:
        np.testing.assert_array_equal(sub[k], ep[k][[7, 0, 11]])
    assert hs.invalid_counts == {}


def test_float16_offsets_beat_absolute_float16(tmp_path):
    """Why offsets: storing absolute camera-frame vertices in float16 would lose ~8x the precision."""
    verts, kp, faces = _hands(6, seed=3)
    HandSidecarWriter(tmp_path, faces).write_episode(0, verts, kp)
    ours = np.abs(HandSidecar(tmp_path).episode(0)["vertices"] - verts).max()
    absolute = np.abs(verts.astype(np.float16).astype(np.float32) - verts).max()
    assert ours * 4 < absolute


def test_non_finite_hand_marked_invalid_and_counted_once(tmp_path, caplog):
    verts, kp, faces = _hands(10, seed=1)
    verts[3, 0, 17, 1] = np.nan  # left hand, frame 3
    kp[5, 1, 8, 2] = np.inf  # right hand, frame 5
    verts[6, 1, 2, 0] = np.nan  # frame 6 right: already invalid, must not be counted
    valid = np.ones((10, 2), bool)
    valid[6, 1] = False
    HandSidecarWriter(tmp_path, faces).write_episode(2, verts, kp, valid)
    HandSidecarWriter(tmp_path, faces).write_episode(3, *_hands(10, seed=2)[:2])

    hs = HandSidecar(tmp_path)
    with caplog.at_level(logging.WARNING, logger="gala_exp.lerobot.hands"):
        ep = hs.episode(2)
        hs.frames(2, [3, 5])
        hs.episode(3)
    expected = np.ones((10, 2), bool)
    expected[3, 0] = expected[5, 1] = expected[6, 1] = False
    np.testing.assert_array_equal(ep["valid"], expected)
    assert np.isfinite(ep["vertices"]).all() and np.isfinite(ep["keypoints"]).all()
    assert not ep["vertices"][3, 0].any() and not ep["keypoints"][5, 1].any()
    np.testing.assert_allclose(ep["vertices"][3, 1], verts[3, 1], atol=F16_TOL)  # the other hand is untouched
    assert hs.invalid_counts == {2: 2}
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1
    assert "2 hand(s)" in warnings[0].getMessage() and "episode 2" in warnings[0].getMessage()


def test_schema_version_checked(tmp_path):
    verts, kp, faces = _hands(4)
    HandSidecarWriter(tmp_path, faces).write_episode(0, verts, kp)
    info_path = tmp_path / "hands" / "info.json"
    info = json.loads(info_path.read_text())
    info["schema_version"] = 99
    info_path.write_text(json.dumps(info))
    with pytest.raises(ValueError, match=r"info\.json.*schema_version 99"):
        HandSidecar(tmp_path)
    # A stray episode file of another version is caught too.
    info["schema_version"] = 1
    info_path.write_text(json.dumps(info))
    path = tmp_path / "hands" / "chunk-000" / "episode_000000.npz"
    with np.load(path) as z:
        arrays = dict(z)
    arrays["schema_version"] = np.int64(7)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match="episode_000000.npz.*schema_version 7"):
        HandSidecar(tmp_path).episode(0)


def test_shape_errors_at_write_time(tmp_path):
    verts, kp, faces = _hands(5)
    w = HandSidecarWriter(tmp_path, faces)
    with pytest.raises(ValueError, match=r"vertices.*\(T, 2, 126, 3\)"):
        w.write_episode(0, verts[:, :, :100], kp)
    with pytest.raises(ValueError, match=r"vertices"):
        w.write_episode(0, verts[:, 0], kp)
    with pytest.raises(ValueError, match=r"keypoints.*\(5, 2, 21, 3\)"):
        w.write_episode(0, verts, kp[:, :, :20])
    with pytest.raises(ValueError, match=r"keypoints"):
        w.write_episode(0, verts, kp[:4])
    with pytest.raises(ValueError, match=r"valid.*bool \(5, 2\)"):
        w.write_episode(0, verts, kp, np.ones((5, 2), np.int64))
    with pytest.raises(ValueError, match="faces"):
        HandSidecarWriter(tmp_path / "b", faces[:, :2])
    with pytest.raises(ValueError, match="vertex 125"):
        HandSidecarWriter(tmp_path / "c", faces, num_vertices=100)
    with pytest.raises(ValueError, match="metres"):
        w.write_episode(0, verts * 1e6, kp)  # millimetres-or-worse: beyond float16
    with pytest.raises(ValueError, match="topolog"):
        HandSidecarWriter(tmp_path, faces[::-1])  # another topology for the same sidecar
    assert not (tmp_path / "hands" / "chunk-000").exists()  # nothing half-written


def test_missing_and_corrupt_episode(tmp_path):
    verts, kp, faces = _hands(4)
    w = HandSidecarWriter(tmp_path, faces)
    w.write_episode(0, verts, kp)
    hs = HandSidecar(tmp_path)
    assert hs.has_episode(0) and not hs.has_episode(1)
    with pytest.raises(FileNotFoundError, match="episode_000001.npz"):
        hs.episode(1)
    w.episode_path(2).write_bytes(b"not a zip file" * 10)
    with pytest.raises(ValueError, match="corrupt.*episode_000002.npz"):
        hs.episode(2)
    with pytest.raises(IndexError, match="4 frames"):
        hs.frames(0, [4])
    with pytest.raises(FileNotFoundError, match="info.json"):
        HandSidecar(tmp_path / "elsewhere")


def test_human_fixture_dataset_with_sidecar(human_v30):
    ds = open_dataset(human_v30)
    assert ds.video_keys == [HUMAN_CAMERA] and "observation.state" not in ds.features
    hs = HandSidecar(human_v30)
    for e, ep in enumerate(ds.episodes):
        hands = hs.episode(e)
        assert len(hands["valid"]) == ep.length  # one row per frame of the episode
        assert not hands["valid"][:3, 0].any() and hands["valid"][3:].all()
        written = human_v30.episodes[e]["hands"]
        np.testing.assert_allclose(hands["vertices"], written["vertices"], atol=F16_TOL)
        np.testing.assert_array_equal(hands["keypoints"], written["keypoints"])
    item = ds[ds.episodes[1].dataset_from_index + 4]
    assert item[HUMAN_CAMERA].shape == (3, 32, 32) and item["task"] == human_v30.episodes[1]["task"]
    assert int(item["frame_index"]) == 4
    np.testing.assert_array_equal(hs.faces, human_v30.faces)
