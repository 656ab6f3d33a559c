"""HOI4D -> LeRobot v3.0 + the hand sidecar, on a release the test writes in HOI4D's documented layout (MANO pickles
posed with a MANO-format file the test writes): compared field by field with the poses that made it, resumed by
digest, bad files named, a wrong reading refused, the same dataset on Ray Data as in-process, and the result read by
the DataModule into a training batch."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import torch

from gala_exp.hands.mano import ManoModel
from gala_exp.lerobot import open_dataset
from gala_exp.lerobot.hands import HandSidecar
from gala_exp.lerobot.video import iter_frames
from gala_exp.prepare.hoi4d import CAMERA, HOI4D
from gala_exp.prepare.pipeline import prepare
from gala_exp.synth.releases import write_hoi4d_release
from gala_testing import small_datamodule

SIZE = (48, 64)
FRAMES = 12


@pytest.fixture(scope="module")
def release(tmp_path_factory, mano_dir):
    root = tmp_path_factory.mktemp("hoi4d_release")
    models = [ManoModel.load(mano_dir / f"MANO_{s}.pkl") for s in ("RIGHT", "LEFT")]
    truth = write_hoi4d_release(root, *models, sequences=3, frames=FRAMES, seed=4)
    return root, truth


def _fresh(release, tmp_path):
    root = tmp_path / "release"
    shutil.copytree(release[0], root)
    return root


@pytest.fixture(scope="module")
def converted(tmp_path_factory, release, mano_dir):
    out = tmp_path_factory.mktemp("hoi4d_out")
    m = prepare(HOI4D(mano_dir, image_size=SIZE), release[0], out / "hoi4d", out / "work", engine="local",
                progress=False)
    return out, m


def test_the_converted_dataset_holds_the_release_field_by_field(converted, release):
    (out, m), (root, truth) = converted, release
    assert (m["units"], m["ok"], m["errors"], m["bad_files"]) == (3, 3, [], [])
    ds = open_dataset(out / "hoi4d", video_keys=[CAMERA])
    info = json.loads((out / "hoi4d" / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 15.0 and info["total_frames"] == 3 * FRAMES
    assert info["features"][CAMERA]["shape"] == [*SIZE, 3]
    hands = HandSidecar(out / "hoi4d")
    assert (hands.num_vertices, hands.topology) == (778, "mano")
    for ep, rel in enumerate(sorted(truth)):  # episodes in the order of their relative paths
        t = truth[rel]
        got = hands.episode(ep)
        np.testing.assert_array_equal(got["valid"], t["valid"])
        assert got["valid"][:, 1].all() and not got["valid"][-3:, 0].any()  # the left hand's missing frames
        np.testing.assert_allclose(got["keypoints"][t["valid"]], t["keypoints"][t["valid"]], atol=1e-6)
        np.testing.assert_allclose(got["vertices"][t["valid"]], t["vertices"][t["valid"]], atol=2e-4)  # float16
        # the frames: the release's video resized, against an independent resize (PIL) of its own decode
        from PIL import Image

        src = np.stack([f for f, _ in iter_frames(root / "HOI4D_release" / rel / "align_rgb" / "image.mp4")])
        want = np.stack([np.asarray(Image.fromarray(f).resize(SIZE[::-1], Image.BICUBIC)) for f in src])
        frames = ds.get_video_frames(ep, np.arange(FRAMES), CAMERA)
        assert frames.shape == (FRAMES, *SIZE, 3)
        assert np.abs(frames.astype(float) - want).mean() < 6.0
        parts = rel.split("/")
        assert ds.episode(ep).tasks == (f"HOI4D category {parts[2]}, object {parts[3]}, task {parts[6]}",)
    for e in m["episodes"]:
        assert e["checks"]["reprojection_px_median"] < 0.01 and e["checks"]["kps2D_order"] == "openpose"
    assert json.loads((out / "hoi4d" / "meta" / "prepare_manifest.json").read_text())["ok"] == 3


def test_a_rerun_reuses_every_finished_episode_and_redoes_only_what_changed(tmp_path, release, mano_dir):
    root = _fresh(release, tmp_path)
    conv = HOI4D(mano_dir, image_size=SIZE)
    args = (root, tmp_path / "ds", tmp_path / "work")
    first = prepare(conv, *args, engine="local", progress=False)
    assert (first["converted"], first["reused"]) == (3, 0)
    again = prepare(conv, *args, engine="local", progress=False)
    assert (again["converted"], again["reused"], again["ok"]) == (0, 3, 3)
    # a run killed inside one episode: its folder has no result.json -> that episode alone is redone
    (tmp_path / "work" / ".work" / sorted(os.listdir(tmp_path / "work" / ".work"))[0] / "result.json").unlink()
    killed = prepare(conv, *args, engine="local", progress=False)
    assert (killed["converted"], killed["reused"]) == (1, 2)
    # one annotation file changed -> its episode alone; a setting changed -> all of them
    pick = next((root / "Hand_pose" / "handpose_right_hand").rglob("3.pickle"))
    os.utime(pick, ns=(pick.stat().st_atime_ns, pick.stat().st_mtime_ns + 10**9))
    touched = prepare(conv, *args, engine="local", progress=False)
    assert (touched["converted"], touched["reused"]) == (1, 2)
    other = prepare(HOI4D(mano_dir, image_size=(32, 48)), *args, engine="local", progress=False)
    assert other["converted"] == 3
    assert json.loads((tmp_path / "ds" / "meta" / "info.json").read_text())["features"][CAMERA]["shape"] == [32, 48, 3]


def test_bad_files_are_named_and_the_rest_goes_on(tmp_path, release, mano_dir):
    root = _fresh(release, tmp_path)
    rels = sorted(release[1])
    bad_pickle = root / "Hand_pose" / "handpose_right_hand" / rels[0] / "5.pickle"
    bad_pickle.write_bytes(b"\x80\x04 not a pickle")
    video = root / "HOI4D_release" / rels[1] / "align_rgb" / "image.mp4"
    video.write_bytes(video.read_bytes()[:200])  # truncated
    m = prepare(HOI4D(mano_dir, image_size=SIZE), root, tmp_path / "ds", tmp_path / "work", engine="local",
                progress=False)
    assert m["ok"] == 2 and len(m["errors"]) == 1
    err = m["errors"][0]
    assert err["unit"] == rels[1] and err["bad_file"] == f"HOI4D_release/{rels[1]}/align_rgb/image.mp4"
    assert [b["file"] for b in m["bad_files"]] == [f"Hand_pose/handpose_right_hand/{rels[0]}/5.pickle"]
    hands = HandSidecar(tmp_path / "ds")
    valid = hands.episode(0)["valid"]
    assert not valid[5, 1] and valid[4, 1] and valid[6, 1]  # that hand in that frame, nothing else
    assert open_dataset(tmp_path / "ds").num_episodes == 2


def test_a_wrong_reading_of_the_release_is_refused_by_the_reprojection(tmp_path, release, mano_dir):
    # the poses were made without MANO's mean hand pose: reading them with it moves the fingers off kps2D
    m = prepare(HOI4D(mano_dir, image_size=SIZE, flat_hand_mean=False), release[0], tmp_path / "ds",
                tmp_path / "work", engine="local", progress=False)
    assert m["ok"] == 0 and len(m["errors"]) == 3
    assert all("do not project onto HOI4D's kps2D" in e["error"] for e in m["errors"])
    assert not (tmp_path / "ds").exists()


def test_missing_inputs_fail_with_what_to_do(tmp_path, release):
    with pytest.raises(FileNotFoundError, match="HOI4D_release"):
        HOI4D(None).discover(tmp_path)
    m = prepare(HOI4D(None, image_size=SIZE), release[0], tmp_path / "ds", tmp_path / "work", engine="local",
                progress=False)
    assert m["ok"] == 0 and all("MANO_RIGHT.pkl" in e["error"] for e in m["errors"])


def test_ray_data_makes_the_same_dataset(tmp_path, release, mano_dir, converted):
    pytest.importorskip("ray")
    m = prepare(HOI4D(mano_dir, image_size=SIZE), release[0], tmp_path / "ds", tmp_path / "work", engine="ray",
                workers=2, progress=False)
    assert (m["ok"], m["engine"]) == (3, "ray")
    a, b = HandSidecar(converted[0] / "hoi4d"), HandSidecar(tmp_path / "ds")
    for ep in range(3):
        for k in ("vertices", "keypoints", "valid"):
            np.testing.assert_array_equal(a.episode(ep)[k], b.episode(ep)[k])
    fa = open_dataset(converted[0] / "hoi4d", video_keys=[CAMERA]).get_video_frames(1, np.arange(FRAMES), CAMERA)
    fb = open_dataset(tmp_path / "ds", video_keys=[CAMERA]).get_video_frames(1, np.arange(FRAMES), CAMERA)
    np.testing.assert_array_equal(fa, fb)


def test_the_converted_release_feeds_a_stage1_batch(converted, release):
    (out, _), (_, truth) = converted, release
    dm = small_datamodule({"hoi4d": {"embodiment": "human_hand", "root": str(out / "hoi4d"), "cameras": {CAMERA: 0}}},
                          batch_size=6, num_points=256)
    batch = next(iter(dm.train_dataloader()))
    assert batch["image_mask"][:, 0].all() and not batch["image_mask"][:, 1].any()
    rels = sorted(truth)
    for i in range(len(batch["episode"])):
        t = truth[rels[int(batch["episode"][i])]]
        f = int(batch["frame"][i])
        for side in (0, 1):
            assert bool(batch["hand_valid"][i, 0, side]) == bool(t["valid"][f, side])
            if t["valid"][f, side]:
                torch.testing.assert_close(batch["hand_keypoints"][i, 0, side].double(),
                                           torch.as_tensor(t["keypoints"][f, side]), atol=1e-5, rtol=0)
