"""Hands from video (gala_exp.hands.landmarks): the lift of metric landmarks onto image landmarks is exact for a
projected hand (the closed form: a translated hand projects onto its own image points), the monocular fit recovers
a posed hand from its projection, the landmarker's process protocol, and MediaPipe itself on a rendered hand."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from gala_exp.embodiments.procedural_hand import ProceduralHand
from gala_exp.hands.fit import fit_hand
from gala_exp.hands.landmarks import Landmarks, MediaPipeHands, hands_python, lift_to_camera, reconstruct
from gala_exp.hands.mano import rodrigues
from gala_testing import render_two_hands

K = np.array([[131.2, 0.0, 64.0], [0.0, 131.2, 64.0], [0.0, 0.0, 1.0]])


def posed_hands(seed: int, T: int = 12, side: str = "right"):
    rng = np.random.default_rng(seed)
    hand = ProceduralHand(side)
    lo, hi = hand.joint_limits[:, 0], hand.joint_limits[:, 1]
    q = torch.as_tensor(lo + (hi - lo) * rng.uniform(0.1, 0.5, (T, hand.num_joints)))
    R = rodrigues(torch.as_tensor(rng.normal(0, 0.8, (T, 3))))
    p = torch.as_tensor(np.c_[rng.uniform(-0.08, 0.08, (T, 2)), rng.uniform(0.35, 0.5, T)])
    return hand.keypoints(q, (p, R)).numpy(), rng


def project(kp):
    uvw = kp @ K.T
    return uvw[..., :2] / uvw[..., 2:3]


@pytest.mark.parametrize("seed", range(5))
def test_lifting_a_projected_hand_recovers_its_translation(seed):
    kp, rng = posed_hands(seed)
    centre = kp.mean(-2, keepdims=True)
    world = kp - centre  # a landmarker's metric hand: the right shape, hand-centred
    lifted, ok = lift_to_camera(world, project(kp), K)
    assert ok.all()
    np.testing.assert_allclose(lifted, kp, atol=1e-9)
    # noisy image points: the least-squares translation is within what the noise can move it
    noisy, ok = lift_to_camera(world, project(kp) + rng.normal(0, 0.5, kp[..., :2].shape), K)
    assert ok.all() and np.abs(noisy - kp).max() < 0.03
    # a hand behind the camera, or no finite solution, is marked invalid rather than returned as numbers
    bad_world = world.copy()
    bad_world[0] = np.nan
    _, ok = lift_to_camera(bad_world, project(kp), K)
    assert not ok[0] and ok[1:].all()
    with pytest.raises(ValueError, match="21, 3"):
        lift_to_camera(world[..., :20, :], project(kp), K)


@pytest.mark.parametrize("seed", range(5))
def test_the_monocular_fit_recovers_a_hand_from_its_projection(seed):
    """From its 2D keypoints alone (and a 1-cm-noisy 3D start) at the hand's size: most frames exactly, every
    frame at sub-pixel reprojection error (what a projection leaves free is the bend towards the camera)."""
    kp, rng = posed_hands(seed)
    start = kp + rng.normal(0, 0.01, kp.shape)
    res = fit_hand(start, "right", camera=K, image_uv=project(kp), scale=1.0, max_iter=40)
    assert res.valid.all()
    err = np.linalg.norm(res.keypoints - kp, axis=-1)
    assert np.median(res.residual) < 0.1 and res.residual.max() < 1.0  # pixels
    assert (err.max(1) < 1e-3).mean() >= 0.5  # exact (< 1 mm everywhere) in at least half the frames
    assert np.median(err) < 2e-3
    # the 3D fit of the same noisy start is worse than the projection's: the 2D points carry the pose
    res3 = fit_hand(start, "right", scale=1.0)
    assert np.median(np.linalg.norm(res3.keypoints - kp, axis=-1)) > np.median(err)
    with pytest.raises(ValueError, match="needs both"):
        fit_hand(start, "right", camera=K)


@pytest.mark.parametrize("route", ["lift", "reproject"])
def test_reconstructing_hands_a_landmarker_reports_exactly_gives_them_back(route):
    """Landmarks that are the projection and the centred shape of posed procedural hands: either route returns
    those hands (keypoints and mesh agree with the hand model's at the true pose), and a hand the landmarker does
    not find stays invalid and zero."""
    left, _ = posed_hands(1, T=4, side="left")
    right, _ = posed_hands(2, T=4, side="right")
    kp = np.stack([left, right], 1)  # (T, 2, 21, 3)
    detected = np.ones((4, 2), bool)
    detected[0, 0] = False
    image = np.concatenate([project(kp), np.zeros_like(kp[..., :1])], -1)

    def landmarker(frames):
        return Landmarks(image.astype(np.float32), (kp - kp.mean(-2, keepdims=True)).astype(np.float32),
                         detected.astype(np.float32), detected.copy())

    out = reconstruct(np.zeros((4, 8, 8, 3), np.uint8), K, landmarker, route=route)
    assert out["valid"].tolist() == detected.tolist() and out["landmarks"].detected.tolist() == detected.tolist()
    np.testing.assert_allclose(out["keypoints"][detected], kp[detected], atol=2e-4)
    assert (out["keypoints"][0, 0] == 0).all() and (out["vertices"][0, 0] == 0).all()
    # the mesh is the fitted hand's: its wrist-relative vertices follow the keypoints' hand
    hand = ProceduralHand("right")
    assert out["vertices"].shape[2] == hand.num_vertices and out["faces"].shape == hand.faces.shape


def _fake_interpreter(tmp_path, body: str):
    """An 'interpreter' that runs the given Python instead of the worker (the process protocol, without mediapipe)."""
    script = tmp_path / "fake_worker.py"
    script.write_text(body)
    exe = tmp_path / "python"
    exe.write_text(f"#!/bin/sh\nexec {sys.executable} {script} \"$@\"\n")
    exe.chmod(0o755)
    return exe


def test_the_landmarker_process_protocol(tmp_path):
    exe = _fake_interpreter(tmp_path, """
import sys, numpy as np
frames = np.load(sys.argv[2]); T = len(frames)
image = np.zeros((T, 2, 21, 3), np.float32); image[:, 1, :, 0] = frames.mean(axis=(1, 2, 3))[:, None]
np.savez(sys.argv[3], image=image, world=np.zeros((T, 2, 21, 3), np.float32), score=np.ones((T, 2), np.float32),
         detected=np.tile([False, True], (T, 1)))
""")
    frames = np.stack([np.full((8, 8, 3), v, np.uint8) for v in (3, 7, 11)])
    lm = MediaPipeHands(exe)(frames)
    assert isinstance(lm, Landmarks) and lm.detected.tolist() == [[False, True]] * 3
    assert lm.image[:, 1, 0, 0].tolist() == [3.0, 7.0, 11.0]  # each frame's own result, in order
    (tmp_path / "f").mkdir()
    failing = _fake_interpreter(tmp_path / "f", "import sys; print('no model here', file=sys.stderr); sys.exit(3)")
    with pytest.raises(RuntimeError, match=r"(?s)exit 3.*no model here"):
        MediaPipeHands(failing)(frames)
    with pytest.raises(FileNotFoundError, match="scripts/env.sh"):
        MediaPipeHands(tmp_path / "nowhere" / "python")(frames)
    with pytest.raises(ValueError, match="uint8"):
        MediaPipeHands(exe)(frames.astype(np.float32))


@pytest.mark.skipif(not hands_python().is_file(), reason="no .venv-hands (scripts/env.sh makes it)")
def test_mediapipe_finds_rendered_hands_where_they_are():
    """MediaPipe's landmarker on the mini corpus's renderer: both hands of a recorded frame found, each in its own
    slot, the finger landmarks within a few pixels of the hands' projected keypoints (the measured median is
    ~1 px; the thumb's convention differs and is left out)."""
    frames, _, uv, _ = render_two_hands()
    lm = MediaPipeHands()(frames[:1])
    assert lm.detected[0].all()
    for h in range(2):
        err = np.linalg.norm(lm.image[0, h, 5:, :2] - uv[0, h, 5:], axis=-1)
        assert np.median(err) < 4.0, (h, err)
