"""The hands-from-video scorer (gala_exp.eval.hands_video) against closed forms: a perfect reconstruction scores zero
keypoint error and the Chamfer floor; a hand moved 10 mm in depth scores 10 mm everywhere, 0 once the wrists are
aligned, +10 signed; and the whole measurement on a dataset with a landmarker that reports the true hands finds
every one, in its slot, on its pixels."""

from __future__ import annotations

import numpy as np
import pytest

from gala_exp.embodiments.procedural_hand import ProceduralHand
from gala_exp.eval.hands_video import measure, score
from gala_exp.hands.landmarks import Landmarks

K = np.array([[100.0, 0.0, 16.0], [0.0, 100.0, 16.0], [0.0, 0.0, 1.0]])


def two_hands(T=6, seed=0):
    rng = np.random.default_rng(seed)
    kp, mesh = np.zeros((T, 2, 21, 3)), np.zeros((T, 2, 801, 3), np.float32)
    for h, side in enumerate(("left", "right")):
        hand = ProceduralHand(side)
        lo, hi = hand.joint_limits[:, 0], hand.joint_limits[:, 1]
        q = lo + (hi - lo) * rng.uniform(0.1, 0.5, (T, hand.num_joints))
        pos = np.c_[np.full(T, -0.08 if h == 0 else 0.08), np.zeros(T), np.full(T, 0.45)]
        R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
        kp[:, h] = hand.keypoints(q, (pos, R))
        mesh[:, h] = hand.mesh(q, (pos, R))[0]
    return kp, mesh, ProceduralHand("right").faces


def test_a_perfect_and_a_shifted_reconstruction_score_as_they_must():
    kp, mesh, faces = two_hands()
    valid = np.ones((len(kp), 2), bool)
    valid[0, 0] = False  # a hand the truth does not have
    found = np.ones_like(valid)
    perfect = score(kp, kp, found, valid, pred_mesh=mesh, true_mesh=mesh, faces_pred=faces, faces_true=faces)
    assert perfect["detection_rate"] == 1.0 and perfect["false_hands"] == 1 and perfect["found"] == valid.sum()
    assert perfect["keypoint_mm"]["all"]["median"] == 0.0 and perfect["wrist_aligned_mm"]["all"]["median"] == 0.0
    c = perfect["chamfer_palm_mm2"]
    # two samplings of the same mesh: the floor, and the reconstruction's value is one such draw
    assert c["median"] == pytest.approx(c["floor_resampled"], rel=0.25) and c["another_frame"] > c["floor_resampled"]
    shift = kp + np.array([0.0, 0.0, 0.010])
    moved = score(shift, kp, found, valid, pred_mesh=mesh + np.float32([0, 0, 0.010]), true_mesh=mesh,
                  faces_pred=faces, faces_true=faces)
    assert moved["keypoint_mm"]["all"]["median"] == pytest.approx(10.0, abs=1e-6)
    assert moved["wrist_aligned_mm"]["all"]["median"] == pytest.approx(0.0, abs=1e-6)
    assert moved["depth_error_mm"]["median_signed"] == pytest.approx(10.0, abs=1e-6)
    assert moved["chamfer_palm_mm2"]["median"] == pytest.approx(c["median"], rel=1e-4)  # the palm frame moves along
    half = score(kp, kp, found & np.array([True, False]), valid)
    assert half["detection_rate"] == pytest.approx(valid[:, 0].sum() / valid.sum())


class TruthLandmarker:
    """Reports the true hands of a dataset (its sidecar) as a landmarker would: image points and a metric hand."""

    def __init__(self, keypoints, valid, K):
        self.kp, self.valid, self.K = keypoints, valid, K

    def __call__(self, frames):
        uvw = self.kp @ self.K.T
        image = np.concatenate([uvw[..., :2] / np.where(self.valid[..., None, None], uvw[..., 2:3], 1.0),
                                np.zeros_like(uvw[..., :1])], -1)
        world = self.kp - self.kp.mean(-2, keepdims=True)
        return Landmarks(np.where(self.valid[..., None, None], image, 0.0).astype(np.float32),
                         world.astype(np.float32), self.valid.astype(np.float32), self.valid.copy())


def test_the_measurement_with_a_landmarker_that_reports_the_truth(tmp_path):
    from gala_exp.lerobot.hands import HandSidecar
    from gala_exp.synth.sample_datasets import make_human_v30

    ds = make_human_v30(tmp_path / "human", episodes=2, length=12)
    truth = HandSidecar(str(ds.root))
    kp = np.concatenate([truth.frames(e, np.arange(0, 12, 2))["keypoints"] for e in range(2)])
    valid = np.concatenate([truth.frames(e, np.arange(0, 12, 2))["valid"] for e in range(2)])
    res, arrays = measure(ds.root, K=K, stride=2, estimator=TruthLandmarker(kp, valid, K))
    assert res["frames"] == len(kp) == 12 and res["slot_right"] == {"left": 1.0, "right": 1.0}
    assert max(res["image_px"].values()) < 1e-3  # its image points are the true ones
    lift = res["routes"]["lift"]
    assert lift["detection_rate"] == 1.0 and lift["false_hands"] == 0
    # the lift is exact; the fit then puts the procedural hand on the fixture's (other) hand model's keypoints
    np.testing.assert_allclose(arrays["true_kp"][valid], kp[valid])
    assert lift["keypoint_mm"]["all"]["median"] < 30.0


@pytest.mark.parametrize("argv, message", [(["--skip-measure"], "needs --dataset-out"),
                                           ([], "needs --out"),
                                           (["--out", "x", "--route", "guess"], "invalid choice")])
def test_the_command_line_refuses_what_it_cannot_do(argv, message, capsys):
    from gala_exp.eval.hands_video import main

    with pytest.raises(SystemExit):
        main(["some/dataset", *argv])
    assert message in capsys.readouterr().err
