"""EgoDex -> LeRobot v3.0 + the hand sidecar, on a release the test writes in EgoDex's documented layout (HDF5 of
ARKit transforms and confidences beside each mp4): the keypoints in the camera frame and the fitted meshes against
the hands that made them, low-confidence hands invalid, the task from the file's description, a wrong camera
convention and broken files refused by name; HOI4D's and EgoDex's datasets (two hand topologies) in one batch."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from gala_exp.hands.mano import ManoModel
from gala_exp.lerobot import open_dataset
from gala_exp.lerobot.hands import HandSidecar
from gala_exp.prepare.egodex import CAMERA, EgoDex
from gala_exp.prepare.hoi4d import HOI4D
from gala_exp.prepare.pipeline import prepare
from gala_exp.synth.releases import write_egodex_release, write_hoi4d_release, write_mano_model
from gala_testing import small_datamodule

SIZE = (54, 96)
FRAMES = 8


@pytest.fixture(scope="module")
def release(tmp_path_factory):
    root = tmp_path_factory.mktemp("egodex_release")
    return root, write_egodex_release(root, episodes=2, frames=FRAMES, image_size=SIZE, seed=3)


@pytest.fixture(scope="module")
def converted(tmp_path_factory, release):
    out = tmp_path_factory.mktemp("egodex_out")
    m = prepare(EgoDex(image_size=SIZE), release[0], out / "egodex", out / "work", engine="local", progress=False)
    return out, m


def test_the_converted_dataset_holds_the_release(converted, release):
    (out, m), (_, truth) = converted, release
    assert (m["ok"], m["errors"]) == (2, [])
    info = json.loads((out / "egodex" / "meta" / "info.json").read_text())
    assert info["fps"] == 30.0 and info["total_frames"] == 2 * FRAMES
    hands = HandSidecar(out / "egodex")
    assert hands.topology == "procedural_hand" and hands.num_vertices == 801
    ds = open_dataset(out / "egodex", video_keys=[CAMERA])
    for ep, rel in enumerate(sorted(truth)):
        t, got = truth[rel], hands.episode(ep)
        np.testing.assert_array_equal(got["valid"], t["valid"])  # the low-confidence frames: invalid
        v = t["valid"]
        np.testing.assert_allclose(got["keypoints"][v], t["keypoints"][v], atol=1e-4)  # camera frame, metres
        err = np.linalg.norm(got["vertices"][v] - t["vertices"][v], axis=-1)
        assert err.mean() < 5e-4 and err.max() < 3e-3  # float16 storage and the fit
        assert ds.episode(ep).tasks == (t["task"],)  # llm_description
    for e in m["episodes"]:
        c = e["checks"]
        assert c["in_front_of_camera"] == 1.0 and c["fit_residual_mm_max"] < 0.5
        assert abs(c["left_scale"] - 1.05) < 1e-3 and abs(c["right_scale"] - 1.05) < 1e-3


def test_a_wrong_camera_convention_and_broken_files_are_refused_by_name(tmp_path, release):
    import shutil

    root = tmp_path / "release"
    shutil.copytree(release[0], root)
    rels = sorted(release[1])
    with h5py.File(root / f"{rels[0]}.hdf5", "r+") as f:  # the camera turned around: hands behind it
        cam = np.asarray(f["transforms/camera"])
        cam[:, :3, :3] = cam[:, :3, :3] @ np.diag([-1.0, 1.0, -1.0])
        f["transforms/camera"][...] = cam
    (root / f"{rels[1]}.mp4").unlink()
    (root / "part1" / "broken").mkdir()
    (root / "part1" / "broken" / "0.hdf5").write_bytes(b"not hdf5")
    (root / "part1" / "broken" / "0.mp4").write_bytes((root / f"{rels[0]}.mp4").read_bytes())
    m = prepare(EgoDex(image_size=SIZE), root, tmp_path / "ds", tmp_path / "work", engine="local", progress=False)
    errors = {e["unit"]: e for e in m["errors"]}
    assert m["ok"] == 0 and set(errors) == {rels[0], rels[1], "part1/broken/0"}
    assert "in front of the camera" in errors[rels[0]]["error"] and errors[rels[0]]["bad_file"] == f"{rels[0]}.hdf5"
    assert errors[rels[1]]["bad_file"] == f"{rels[1]}.mp4" and "missing" in errors[rels[1]]["error"]
    assert errors["part1/broken/0"]["bad_file"] == "part1/broken/0.hdf5"


def test_two_human_releases_with_two_hand_topologies_make_one_batch(tmp_path, converted, release):
    mano = tmp_path / "mano"
    write_mano_model(mano / "MANO_RIGHT.pkl", side="right", seed=1)
    write_mano_model(mano / "MANO_LEFT.pkl", side="left", seed=2)
    write_hoi4d_release(tmp_path / "hoi4d_release", ManoModel.load(mano / "MANO_RIGHT.pkl"),
                        ManoModel.load(mano / "MANO_LEFT.pkl"), sequences=2, frames=10, image_size=(48, 64))
    prepare(HOI4D(mano, image_size=(48, 64)), tmp_path / "hoi4d_release", tmp_path / "hoi4d", tmp_path / "w",
            engine="local", progress=False)
    dm = small_datamodule({"egodex": {"embodiment": "human_hand", "root": str(converted[0] / "egodex"),
                                      "cameras": {CAMERA: 0}},
                           "hoi4d": {"embodiment": "human_hand", "root": str(tmp_path / "hoi4d"),
                                     "cameras": {CAMERA: 0}}}, goal_offset_s=0.1)
    seen = set()
    truth = release[1]
    rels = sorted(truth)
    for batch, _ in zip(dm.train_dataloader(), range(6)):
        assert batch["hand_vertices"].shape[-2] == 801  # padded to the larger topology
        seen |= set(batch["dataset"].tolist())
        for i in np.nonzero(batch["dataset"].numpy() == 0)[0]:
            t = truth[rels[int(batch["episode"][i])]]
            f = int(batch["frame"][i])
            for side in (0, 1):
                assert bool(batch["hand_valid"][i, 0, side]) == bool(t["valid"][f, side])
    assert seen == {0, 1}
