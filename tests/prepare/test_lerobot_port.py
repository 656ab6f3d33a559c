"""Releases that are LeRobot datasets: RoboCasa-GR1's per-task GR00T v2.0 datasets merged into one v3.0 dataset
(episodes' mp4s copied bit for bit, states and actions equal, modality.json carried, read by the DataModule as
GR-1), the dataset lerobot itself wrote (DROID-like v3.0) converted and compared with what lerobot's own reader
returned, and a dataset with the wrong schema refused with what differs."""

from __future__ import annotations

import numpy as np
import pytest

from gala_exp.lerobot import open_dataset
from gala_exp.prepare.lerobot_port import LeRobotPort
from gala_exp.prepare.pipeline import prepare
from gala_exp.synth.sample_datasets import make_gr1_v20, reference_dir
from gala_testing import small_datamodule

EGO = "observation.images.ego_view"
DROID_CAMS = ["observation.images.exterior_1_left", "observation.images.wrist_left"]


def _gr1(**kw):
    return LeRobotPort("robocasa_gr1", cameras=[EGO], expect={"versions": ["v2.0", "v2.1"], "fps": 20,
                                                              "state_dim": 44, "action_dim": 44}, **kw)


def _droid():
    return LeRobotPort("droid", cameras=DROID_CAMS, expect={"versions": ["v2.1", "v3.0"], "fps": 15,
                                                            "state_dim": 8, "action_dim": 8})


@pytest.fixture(scope="module")
def gr1_release(tmp_path_factory):
    root = tmp_path_factory.mktemp("robocasa_gr1")
    return root, [make_gr1_v20(root / "gr1_unified.PnPCupToDrawerClose", episodes=2, length=20),
                  make_gr1_v20(root / "gr1_unified.PnPAppleToPlate", episodes=3, length=17, seed=1)]


def test_robocasa_gr1_tasks_merge_into_one_dataset_bit_for_bit(tmp_path, gr1_release):
    root, parts = gr1_release
    m = prepare(_gr1(), root, tmp_path / "gr1", tmp_path / "work", engine="local", progress=False)
    assert (m["ok"], m["errors"], m["frames"]) == (5, [], 2 * 20 + 3 * 17)
    out = open_dataset(tmp_path / "gr1", video_keys=[EGO])
    assert out.version == "v3.0" and out.modality == open_dataset(parts[0].root).modality
    merged = 0
    for part in sorted(parts, key=lambda p: p.root.name):  # datasets in the order of their folder names
        src = open_dataset(part.root, video_keys=[EGO])
        for ep in src.episodes:
            i = np.arange(ep.length)
            for k in ("observation.state", "action"):
                np.testing.assert_array_equal(out.get_frames(merged, i, [k])[k], src.get_frames(ep.episode_index, i, [k])[k])
            np.testing.assert_array_equal(out.get_video_frames(merged, i, EGO), src.get_video_frames(ep.episode_index, i, EGO))
            assert out.episode(merged).tasks == ep.tasks[:1]
            merged += 1
    assert all(e["checks"]["copied"] == [EGO] for e in m["episodes"])  # never re-encoded
    dm = small_datamodule({"robocasa_gr1": {"embodiment": "gr1_fourier", "root": str(tmp_path / "gr1"),
                                            "cameras": {EGO: 0}}})
    batch = next(iter(dm.train_dataloader()))
    assert batch["joints_mask"].any() and batch["image_mask"][:, 0].all()


def test_the_dataset_lerobot_wrote_converts_to_what_lerobots_reader_returned(tmp_path):
    ref = reference_dir() / "lerobot_written"
    m = prepare(_droid(), ref, tmp_path / "droid", tmp_path / "work", engine="local", progress=False)
    assert (m["ok"], m["errors"]) == (3, [])
    out = open_dataset(tmp_path / "droid", video_keys=DROID_CAMS)
    want = np.load(ref / "droid_v30.expected.npz")
    for j, gi in enumerate(want["index"]):
        row = out[int(gi)]
        np.testing.assert_array_equal(row["observation.state"].numpy(), want["state"][j])
        np.testing.assert_array_equal(row["action"].numpy(), want["action"][j])
        assert int(row["episode_index"]) == int(want["episode"][j]) and int(row["frame_index"]) == int(want["frame"][j])
        for cam in DROID_CAMS:  # re-encoded (a v3.0 source's episodes share files): within a decoding tolerance
            assert np.abs(row[cam].numpy() - want[f"img::{cam}"][j]).mean() < 0.02


def test_a_dataset_with_another_schema_is_refused_with_what_differs(tmp_path, gr1_release):
    m = prepare(_droid(), gr1_release[0], tmp_path / "droid", tmp_path / "work", engine="local", progress=False)
    assert m["ok"] == 0 and len(m["errors"]) == 2  # one per dataset, nothing read past its info.json
    e = m["errors"][0]
    assert e["bad_file"].endswith("meta/info.json")
    assert "fps 20.0, expected 15" in e["error"] and "'observation.state' has shape [44], expected [8]" in e["error"]
    assert "camera 'observation.images.wrist_left' missing" in e["error"]
    with pytest.raises(FileNotFoundError, match="no LeRobot dataset"):
        _droid().discover(tmp_path)


def test_the_manifest_separates_the_engines_start_up_from_its_steady_rate(tmp_path, gr1_release):
    """first_result_s is the time to the first finished episode and steady_frames_per_s the rate after it: with
    a converter whose first episode costs an extra 0.6 s (a start-up) and every episode at least 0.1 s, the
    first result comes after >= 0.7 s, the steady rate is bounded by the 0.1 s floor, and it exceeds the
    overall rate that the start-up drags down."""
    import time

    class Slow(LeRobotPort):
        calls = 0

        def convert(self, unit, folder):
            time.sleep(0.7 if Slow.calls == 0 else 0.1)
            Slow.calls += 1
            return super().convert(unit, folder)

    root, _ = gr1_release
    conv = Slow("robocasa_gr1", cameras=[EGO], expect={"versions": ["v2.0", "v2.1"], "fps": 20, "state_dim": 44,
                                                       "action_dim": 44})
    m = prepare(conv, root, tmp_path / "gr1", tmp_path / "work", engine="local", progress=False)
    frames = [e["frames"] for e in m["episodes"]]
    assert m["ok"] == 5 and m["first_result_s"] >= 0.7
    assert m["steady_frames_per_s"] <= max(frames) / 0.1
    assert m["steady_frames_per_s"] > m["convert_frames_per_s"]
    from gala_exp.prepare.pipeline import _steady_rate

    # two workers: each one's first result carries its start-up, so the rate starts from the second result
    assert _steady_rate([(5.0, 10), (5.1, 10), (6.1, 10), (7.1, 10)], 2) == pytest.approx(20 / 2.0)
    assert _steady_rate([(5.0, 10), (5.1, 10), (6.1, 10)], 2) is None  # too few results to tell
