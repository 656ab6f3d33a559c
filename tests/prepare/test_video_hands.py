"""The human converters' video route (gala_exp.prepare.video_hands): HOI4D and EgoDex converted with a
reconstructor run on their decoded frames instead of their annotations — a stand-in whose answer is a closed form
of the intrinsics it receives, so the stored hands show that it ran on every episode's frames with the release's
1080p intrinsics scaled to the stored size; the release's annotation becomes the episode's check (their keypoint
distance, recomputed here from the fixture's truth)."""

from __future__ import annotations

import numpy as np
import pytest

from gala_exp.hands.landmarks import hands_python
from gala_exp.hands.mano import ManoModel
from gala_exp.lerobot.hands import HandSidecar
from gala_exp.prepare.egodex import EgoDex
from gala_exp.prepare.hoi4d import HOI4D
from gala_exp.prepare.pipeline import prepare
from gala_exp.prepare.units import unit_digest
from gala_exp.prepare.video_hands import VideoHands, scaled_intrinsics
from gala_exp.synth.releases import write_egodex_release, write_hoi4d_release
from gala_testing import StandInReconstructor

STAND_IN = {"_target_": "gala_testing.StandInReconstructor", "depth": 0.5, "vertices": 5}
FRAMES = 6


def _by_hand(K, size):
    """1920 x 1080 intrinsics for frames of `size` (height, width), written out."""
    h, w = size
    sx, sy = w / 1920, h / 1080
    return np.array([[K[0, 0] * sx, 0, (K[0, 2] + 0.5) * sx - 0.5], [0, K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5],
                     [0, 0, 1]])


@pytest.mark.parametrize("kind", ["hoi4d", "egodex"])
def test_the_video_route_stores_the_reconstructors_hands_and_checks_them_against_the_annotation(kind, tmp_path,
                                                                                                mano_dir):
    root = tmp_path / "release"
    if kind == "hoi4d":
        size = (48, 64)
        models = [ManoModel.load(mano_dir / f"MANO_{s}.pkl") for s in ("RIGHT", "LEFT")]
        truth = write_hoi4d_release(root, *models, sequences=2, frames=FRAMES, seed=4)
        conv = HOI4D(mano_dir, image_size=size, hands="video", reconstructor=STAND_IN)
        K = {rel: t["intrinsics"] for rel, t in truth.items()}
        ann_valid = {rel: t["valid"] for rel, t in truth.items()}
    else:
        size = (54, 96)
        truth = write_egodex_release(root, episodes=2, frames=FRAMES, image_size=size, seed=3,
                                     low_confidence_frames=2)
        conv = EgoDex(image_size=size, hands="video", reconstructor=STAND_IN)
        K = {rel: np.array([[736.6, 0.0, 960.0], [0.0, 736.6, 540.0], [0.0, 0.0, 1.0]]) for rel in truth}
        ann_valid = {}
        for rel, t in truth.items():  # the left hand untracked (confidence 0.05) in the last two frames
            v = t["valid"].copy()
            v[-2:, 0] = False
            ann_valid[rel] = v
    m = prepare(conv, root, tmp_path / "ds", tmp_path / "work", engine="local", progress=False)
    assert (m["units"], m["ok"], m["errors"]) == (2, 2, [])
    hands = HandSidecar(tmp_path / "ds")
    assert (hands.topology, hands.num_vertices) == ("stand_in", 5)
    for ep, rel in enumerate(sorted(truth)):
        got = hands.episode(ep)
        want = StandInReconstructor.keypoints(_by_hand(K[rel], size), size[1], size[0], FRAMES)
        assert got["valid"][:, 1].all() and got["valid"][::2, 0].all() and not got["valid"][1::2, 0].any()
        v = got["valid"]
        np.testing.assert_allclose(got["keypoints"][v], want[v], atol=1e-5)
        np.testing.assert_allclose(got["vertices"][v], want[v][:, :5], atol=2e-3)  # float16 offsets
        checks = next(e["checks"] for e in m["episodes"] if e["unit"] == rel)
        both = v & ann_valid[rel]
        d = np.linalg.norm(want[both] - truth[rel]["keypoints"][both], axis=-1) * 1000
        assert checks["both_hands"] == int(both.sum()) and checks["video_hands"] == int(v.sum())
        assert checks["video_vs_annotation_mm_median"] == pytest.approx(np.median(d), rel=1e-4)


def test_the_route_is_part_of_the_digest_and_checked(tmp_path):
    from gala_exp.prepare.units import Unit

    unit = Unit(id="a", root=str(tmp_path), files=(), task="t", meta={})
    digests = {unit_digest(unit, "egodex", EgoDex(**kw).settings()) for kw in
               ({}, {"hands": "video", "reconstructor": STAND_IN},
                {"hands": "video", "reconstructor": {**STAND_IN, "depth": 0.6}},
                {"hands": "video", "reconstructor": STAND_IN, "intrinsics_size": (1280, 720)})}
    assert len(digests) == 4
    # the annotation route ignores a reconstructor config it does not use
    assert EgoDex(reconstructor=STAND_IN).settings() == EgoDex().settings()
    assert VideoHands("video").config == {"_target_": "gala_exp.hands.landmarks.LandmarkReconstructor",
                                          "route": "lift"}  # the embedded default
    with pytest.raises(ValueError, match="needs a reconstructor config with a _target_"):
        VideoHands("video", {"route": "lift"})
    with pytest.raises(ValueError, match="hands must be one of"):
        VideoHands("mediapipe")
    with pytest.raises(ValueError, match="positive"):
        VideoHands("annotations", intrinsics_size=(0, 10))


def test_scaled_intrinsics_keep_every_pixels_ray():
    """A release pixel's centre and the same point in the resized frame (its centre's coordinate scaled) see the
    same ray."""
    rng = np.random.default_rng(0)
    K = np.array([[1000.0, 0, 955.3], [0, 1010.0, 541.2], [0, 0, 1]])
    Ks = scaled_intrinsics(K, (1920, 1080), (426, 240))
    u, v = rng.uniform(0, 1920, 50), rng.uniform(0, 1080, 50)
    us, vs = (u + 0.5) * 426 / 1920 - 0.5, (v + 0.5) * 240 / 1080 - 0.5
    ray = np.c_[u, v, np.ones(50)] @ np.linalg.inv(K).T
    ray_s = np.c_[us, vs, np.ones(50)] @ np.linalg.inv(Ks).T
    np.testing.assert_allclose(ray, ray_s, atol=1e-9)


def test_experiment_prepare_runs_the_video_route_from_its_config(tmp_path):
    """The real command's config: source=egodex with hands=video and a reconstructor given on the command line,
    through the task (converter instantiated by Hydra, the reconstructor left as a config for the workers)."""
    import pickle

    from gala_exp.tasks import prepare as prepare_task
    from gala_testing import compose_config

    root = tmp_path / "release"
    write_egodex_release(root, episodes=1, frames=FRAMES, image_size=(54, 96), seed=5)
    cfg = compose_config(["experiment=prepare", "source=egodex", f"source.release={root}",
                          f"source.output={tmp_path / 'ds'}", f"source.work={tmp_path / 'work'}",
                          "source.converter.image_size=[54,96]", "source.converter.hands=video",
                          "source.converter.reconstructor={_target_: gala_testing.StandInReconstructor, depth: 0.4}"],
                         tmp_path=tmp_path)
    assert cfg.source.converter.reconstructor._target_ == "gala_testing.StandInReconstructor"
    import hydra

    conv = hydra.utils.instantiate(cfg.source.converter)
    assert conv.route.config == {"_target_": "gala_testing.StandInReconstructor", "depth": 0.4}
    assert pickle.loads(pickle.dumps(conv)).route._built is None  # workers build their own
    totals = prepare_task.prepare_task(cfg, engine="local", progress=False)
    assert (totals["ok"], totals["errors"]) == (1, 0)
    got = HandSidecar(tmp_path / "ds").episode(0)
    want = StandInReconstructor.keypoints(_by_hand(np.array([[736.6, 0, 960], [0, 736.6, 540], [0, 0, 1]]),
                                                   (54, 96)), 96, 54, FRAMES, depth=0.4)
    np.testing.assert_allclose(got["keypoints"][got["valid"]], want[got["valid"]], atol=1e-5)


@pytest.mark.skipif(not hands_python().is_file(), reason="no .venv-hands (scripts/env.sh makes it)")
def test_the_embedded_default_reconstructs_rendered_hands_through_the_converter(tmp_path):
    """The whole default route, nothing stood in: an EgoDex episode made of the mini corpus renderer's frames of both
    hands (their true joints as the annotation), converted with hands=video — MediaPipe's landmarker in its own
    environment, lifted and fitted with the procedural hand — finds both hands in every frame, and the manifest's
    comparison with the annotation lands within what results §6 measured for this route on the mini corpus (a
    65 mm median keypoint error, mostly depth): under 150 mm; the image projection of the stored keypoints within
    a few pixels of the truth's (the lift puts them on MediaPipe's image landmarks)."""
    from gala_exp.synth.releases import write_egodex_from_video
    from gala_testing import render_two_hands

    frames, kps, pix, K = render_two_hands(shifts_m=(0.0, 0.004, -0.004))
    H, W = frames.shape[1:3]
    write_egodex_from_video(tmp_path / "release", frames, kps, np.ones((3, 2), bool), K, fps=30.0)
    conv = EgoDex(image_size=(H, W), hands="video", intrinsics_size=(W, H))
    m = prepare(conv, tmp_path / "release", tmp_path / "ds", tmp_path / "work", engine="local", progress=False)
    assert (m["ok"], m["errors"]) == (1, [])
    checks = m["episodes"][0]["checks"]
    assert checks["video_hands"] == 6 and checks["both_hands"] == 6
    assert checks["video_vs_annotation_mm_median"] < 150.0
    got = HandSidecar(tmp_path / "ds")
    assert got.topology == "procedural_hand"
    stored = got.episode(0)["keypoints"]
    uvw = stored @ K.T
    err = np.linalg.norm(uvw[..., :2] / uvw[..., 2:] - pix, axis=-1)[..., 5:]  # fingers (the thumb's convention
    assert np.median(err) < 6.0, np.median(err)                              # differs, results §6)


def test_a_dataset_made_again_with_reconstructed_hands_keeps_every_other_byte_and_resumes(tiny_data_dir, tmp_path):
    """``reconstruct_dataset``: the tiny mini corpus's human source again, its sidecar the stand-in's answer for each
    episode's own frame count and size with the K given; its video and data the original's (linked), so a source
    opened on it decodes the same frames; a re-run redoes nothing, other settings are refused."""
    import json
    import os

    from gala_exp.data.sources import PairSource, SourceConfig
    from gala_exp.lerobot import open_dataset
    from gala_exp.prepare.video_hands import MANIFEST, reconstruct_dataset

    human = tiny_data_dir / "mini" / "human"
    out = tmp_path / "video" / "human"
    K = np.array([[100.0, 0, 63.5], [0, 100.0, 63.5], [0, 0, 1]])
    m = reconstruct_dataset(human, out, K, reconstructor=STAND_IN, progress=False)
    reader = open_dataset(str(human))
    H, W = reader.features[reader.video_keys[0]]["shape"][:2]
    hands = HandSidecar(out)
    assert (hands.topology, hands.num_vertices) == ("stand_in", 5)
    assert m["totals"]["episodes"] == reader.num_episodes and m["totals"]["frames"] == reader.num_frames
    for ep in reader.episodes:
        got = hands.episode(ep.episode_index)
        T = ep.length
        want = StandInReconstructor.keypoints(K, W, H, T, 0.5)
        valid = np.zeros((T, 2), bool)
        valid[:, 1], valid[::2, 0] = True, True
        assert np.array_equal(got["valid"], valid)
        np.testing.assert_allclose(got["keypoints"][valid], want[valid], atol=1e-6)
        assert m["episodes"][str(ep.episode_index)]["hands_found"] == valid.sum()
    assert (out / "videos").is_symlink() and (out / "data").is_symlink() and not (out / "meta").is_symlink()
    assert (out / "meta" / "procedural_hand_pose.npz").read_bytes() == (human / "meta" /
                                                                         "procedural_hand_pose.npz").read_bytes()

    def source(root):
        from gala_exp import embodiments

        cfg = SourceConfig.from_config({"embodiment": "human_hand", "root": str(root),
                                        "cameras": {"observation.images.ego_view": 0}}, name="human")
        return PairSource(cfg, dataset_id=0, embodiment_id=embodiments.vocabulary().index("human_hand"))

    a, b = source(human), source(out)
    assert np.array_equal(a.camera_frames(0, [0, 3], reader.video_keys[0], (32, 32)),
                          b.camera_frames(0, [0, 3], reader.video_keys[0], (32, 32)))
    assert b.hands.topology == "stand_in" and a.hands.topology != "stand_in"

    stamps = {p: os.stat(p).st_mtime_ns for p in (out / "hands").rglob("*.npz")}
    again = reconstruct_dataset(human, out, K, reconstructor=STAND_IN, progress=False)
    assert again["episodes"] == json.loads((out / MANIFEST).read_text())["episodes"] == m["episodes"]
    assert {p: os.stat(p).st_mtime_ns for p in (out / "hands").rglob("*.npz")} == stamps
    with pytest.raises(ValueError, match="other"):
        reconstruct_dataset(human, out, K, reconstructor={**STAND_IN, "depth": 0.6}, progress=False)
    with pytest.raises(ValueError, match="outside the dataset"):
        reconstruct_dataset(human, human / "again", K, reconstructor=STAND_IN, progress=False)
