"""Lifting keypoints to a mesh (hands.fit): keypoints made by the hand model at known joint angles, wrist poses and
a hand size are fitted back — the mesh and angles recovered, for both sides and several seeds; confidences weigh
the keypoints; frames without a usable target are skipped, never NaN. (Fitting the model that made the keypoints
flatters the fit: this checks the solver, not the model's match to real hands.)"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gala_exp.embodiments.procedural_hand import ProceduralHand
from gala_exp.hands.fit import fit_hand


def _hands(side, seed, t=6, scale=1.1):
    rng = np.random.default_rng(seed)
    h = ProceduralHand(side)
    lo, hi = h.joint_limits[:, 0], h.joint_limits[:, 1]
    q = lo + (hi - lo) * rng.uniform(0.2, 0.8, (t, h.num_joints))
    rot = Rotation.random(t, random_state=seed).as_matrix()
    pos = rng.normal(0, 0.2, (t, 3)) + [0.0, 0.0, 0.5]
    kp = pos[:, None] + scale * h.keypoints(q, (np.zeros((t, 3)), rot))
    verts, _ = h.mesh(q, (np.zeros((t, 3)), rot))
    return h, q, kp, pos[:, None] + scale * verts


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_the_fit_recovers_the_hand_that_made_the_keypoints(side, seed):
    h, q, kp, verts = _hands(side, seed)
    f = fit_hand(kp, side, hand=h)
    assert f.valid.all() and abs(f.scale - 1.1) < 1e-3
    assert np.nanmax(f.residual) < 0.5e-3  # RMS keypoint error < 0.5 mm (metres throughout)
    assert np.linalg.norm(f.vertices - verts, axis=-1).mean() < 0.5e-3
    assert np.abs(f.q - q).max() < 0.1  # radians
    assert ((f.q >= h.joint_limits[:, 0] - 1e-12) & (f.q <= h.joint_limits[:, 1] + 1e-12)).all()


def test_confidences_weigh_the_keypoints_and_bad_frames_are_skipped():
    h, q, kp, verts = _hands("right", 7, t=4)
    noisy = kp.copy()
    noisy[:, 8] += [0.03, 0.0, 0.0]  # the index tip 3 cm off
    w = np.ones((4, 21))
    w[:, 8] = 0.0
    f = fit_hand(noisy, "right", weights=w, hand=h)
    assert np.linalg.norm(f.vertices - verts, axis=-1).mean() < 1e-3  # the bad keypoint ignored
    unweighted = fit_hand(noisy, "right", hand=h)
    assert np.nanmin(unweighted.residual) > 3e-3  # it cannot be explained: the residual shows it
    kp[1, 3] = np.nan
    kp[2, :] = 0.0  # a degenerate palm
    f = fit_hand(kp, "right", hand=h)
    assert f.valid.tolist() == [True, False, False, True]
    assert np.isfinite(f.vertices).all() and not f.vertices[1:3].any() and np.isnan(f.residual[1:3]).all()
    with pytest.raises(ValueError, match=r"\(T, 21, 3\)"):
        fit_hand(kp[:, :20], "right")
