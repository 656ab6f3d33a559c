"""The WiLoR / HaMeR-style route (gala_exp.hands.mesh_regressor) against projective geometry: a MANO hand placed in
front of a pinhole camera, a stand-in network that answers the hand's true MANO parameters and the weak-perspective
camera *fitted by least squares to the true projections in its patch*, and the reconstructor must put the hand back
where it was — exactly in the far field (where weak perspective is exact), within the weak-perspective error near;
the patch sampler against a frame whose pixels encode their own coordinates; the left hand through the mirror."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gala_exp.hands.mano import ManoModel
from gala_exp.hands.mesh_regressor import (Detection, MeshReconstructor, WiLoR, crop_patches, patch_box,
                                           perspective_translation)
from gala_exp.synth.releases import write_mano_model


@pytest.fixture(scope="module")
def mano(tmp_path_factory):
    return ManoModel.load(write_mano_model(tmp_path_factory.mktemp("mano") / "MANO_RIGHT.pkl", seed=5))


def _project(points, K):
    p = points @ K.T
    return p[..., :2] / p[..., 2:]


def _fit_weak_perspective(model_points, uv, centre, side, mirror):
    """Least squares (s, tx, ty): the patch's normalised coordinates of the projections = s (X + t)."""
    xn = (uv[:, 0] - centre[0]) / (side / 2) * (-1.0 if mirror else 1.0)
    yn = (uv[:, 1] - centre[1]) / (side / 2)
    n = len(model_points)
    A = np.zeros((2 * n, 3))
    A[:n, 0], A[:n, 1] = model_points[:, 0], 1.0
    A[n:, 0], A[n:, 2] = model_points[:, 1], 1.0
    (s, a, b), *_ = np.linalg.lstsq(A, np.concatenate([xn, yn]), rcond=None)
    return np.array([s, a / s, b / s])


def _scene(mano, rng, K, depth, W, H):
    """Two hands: the right one posed, the left one the mirror image of another posed right hand."""
    truth = {}
    for slot in (0, 1):
        go = Rotation.random(random_state=rng.integers(1 << 30)).as_rotvec()
        pose = 0.3 * rng.standard_normal(45)
        betas = 0.5 * rng.standard_normal(10)
        out = mano(torch.tensor(go[None]), torch.tensor(pose[None]), torch.tensor(betas[None]))
        v, k = out["vertices"][0].numpy(), out["keypoints"][0].numpy()
        model_v = v.copy()
        if slot == 0:  # a left hand is a mirrored right hand
            v, k = v * [-1, 1, 1], k * [-1, 1, 1]
        T = np.array([-0.15 if slot == 0 else 0.15, 0.02 * rng.standard_normal(), depth])
        truth[slot] = {"go": go, "pose": pose, "betas": betas, "model_v": model_v, "vertices": v + T,
                       "keypoints": k + T}
    return truth


class _Detector:
    def __init__(self, truth, K, extra=()):
        self.truth, self.K, self.extra = truth, K, list(extra)

    def __call__(self, frame):
        dets = list(self.extra)
        for slot, h in self.truth.items():
            uv = _project(h["vertices"], self.K)
            dets.append(Detection((*uv.min(0), *uv.max(0)), slot == 1, 0.9))
        return dets


class _Regressor:
    """The stand-in network: for each patch (in the reconstructor's order: frame, then slot) the truth's MANO
    parameters and the weak-perspective camera fitted to the truth's projections in that patch."""

    def __init__(self, truth, K, reconstructor_box):
        self.truth, self.K, self.box = truth, K, reconstructor_box
        self.patches = []

    def __call__(self, patches):
        self.patches.append(patches)
        out = {"global_orient": [], "hand_pose": [], "betas": [], "pred_cam": []}
        for slot in sorted(self.truth)[:len(patches)]:
            h = self.truth[slot]
            uv = _project(h["vertices"], self.K)
            cx, cy, side = self.box(slot)
            out["pred_cam"].append(_fit_weak_perspective(h["model_v"], uv, (cx, cy), side, mirror=slot == 0))
            out["global_orient"].append(Rotation.from_rotvec(h["go"]).as_matrix()[None])  # (1, 3, 3) as WiLoR's
            out["hand_pose"].append(Rotation.from_rotvec(h["pose"].reshape(15, 3)).as_matrix())
            out["betas"].append(h["betas"])
        return {k: torch.tensor(np.stack(v)) for k, v in out.items()}


@pytest.mark.parametrize("seed", range(5))
def test_hands_come_back_where_they_were(mano, seed):
    """Far (20 m) and near the optical axis (0.4 degrees), where a weak-perspective patch camera is exact up to
    the hand's depth extent over its distance (< 1%): both hands return to within 1% of their distance, their
    reprojected keypoints within a pixel, their shape exactly — the mirror of the left hand, its camera's x offset,
    the patch's centre and side and the intrinsics all enter (a wrong sign in any is metres off)."""
    rng = np.random.default_rng(seed)
    W, H, depth = 640, 480, 20.0
    K = np.array([[13000.0, 0, 320.0], [0, 13000.0, 250.0], [0, 0, 1]])  # the hands ~100-150 px
    truth = _scene(mano, rng, K, depth, W, H)
    frames = np.zeros((1, H, W, 3), np.uint8)
    det = _Detector(truth, K, extra=[Detection((10, 10, 40, 40), True, 0.1),  # below min_score: dropped
                                     Detection((0, 0, 30, 50), True, 0.5)])  # a weaker right hand: loses

    def box(slot):
        uv = _project(truth[slot]["vertices"], K)
        return patch_box((*uv.min(0), *uv.max(0)))

    reg = _Regressor(truth, K, box)
    out = MeshReconstructor(det, reg, mano)(frames, K)
    assert out["valid"].tolist() == [[True, True]] and out["score"].tolist() == [[0.9, 0.9]]
    assert out["vertices"].shape == (1, 2, 778, 3) and out["faces"].shape == (1538, 3)
    for slot in (0, 1):
        err = np.linalg.norm(out["keypoints"][0, slot] - truth[slot]["keypoints"], axis=-1)
        assert err.max() < 0.01 * depth, (slot, err.max())
        px = np.linalg.norm(_project(out["keypoints"][0, slot], K) - _project(truth[slot]["keypoints"], K), axis=-1)
        assert px.max() < 1.0, (slot, px.max())
        assert np.allclose(out["vertices"][0, slot] - out["keypoints"][0, slot, :1],
                           truth[slot]["vertices"] - truth[slot]["keypoints"][:1], atol=1e-5)  # the shape exact
    assert reg.patches[0].shape == (2, 3, 256, 256)


@pytest.mark.parametrize("seed", range(5))
def test_the_patch_camera_is_exact_for_a_fronto_parallel_object_anywhere(seed):
    """A planar object parallel to the image plane projects exactly affinely, off axis and near too: the
    weak-perspective fit to its projections converts back to its true translation (square pixels)."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(300, 1500)
    K = np.array([[f, 0, rng.uniform(200, 400)], [0, f, rng.uniform(150, 300)], [0, 0, 1]])
    model = np.c_[rng.uniform(-0.08, 0.08, (50, 2)), np.zeros(50)]
    T = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 0.2), rng.uniform(0.3, 1.5)])
    uv = _project(model + T, K)
    for mirror in (False, True):
        centre, side = uv.mean(0) + rng.normal(0, 5, 2), rng.uniform(80, 300)  # any patch around it
        cam = _fit_weak_perspective(model * ([-1, 1, 1] if mirror else 1), uv, centre, side, mirror)
        if mirror:
            cam[1] *= -1  # what the reconstructor does to a mirrored patch's camera
        assert np.allclose(perspective_translation(cam[None], centre[None], np.array([side]), K)[0], T, atol=1e-9)


def test_no_hands_and_bad_inputs():
    frames = np.zeros((3, 32, 32, 3), np.uint8)
    K = np.array([[50.0, 0, 16], [0, 50, 16], [0, 0, 1]])

    class Never:
        def __call__(self, patches):
            raise AssertionError("no detection, no regression")

    mano_stub = type("M", (), {"side": "right", "num_vertices": 778, "faces": torch.zeros(1538, 3, dtype=torch.long)})
    rec = MeshReconstructor(lambda frame: [], Never(), mano_stub())
    out = rec(frames, K)
    assert not out["valid"].any() and out["vertices"].shape == (3, 2, 778, 3) and not out["vertices"].any()
    with pytest.raises(ValueError, match="uint8"):
        rec(frames.astype(np.float32), K)
    with pytest.raises(ValueError, match="intrinsics"):
        rec(frames, np.eye(2))
    with pytest.raises(ValueError, match="right MANO model"):
        MeshReconstructor(lambda f: [], Never(), type("L", (), {"side": "left"})())
    with pytest.raises(ValueError, match="x1 > x0"):
        patch_box((5, 5, 5, 9))
    with pytest.raises(ValueError, match="scale s > 0"):
        perspective_translation(np.array([[0.0, 0, 0]]), np.zeros((1, 2)), np.ones(1), K)


def test_patch_samples_the_frame_where_the_box_says_mirrored_for_left_hands():
    """A frame whose red channel is its x pixel coordinate and green its y (a linear ramp: bilinear is exact)."""
    H, W = 200, 255
    x, y = np.meshgrid(np.arange(W), np.arange(H))
    frame = np.stack([x, y, np.zeros_like(x)], -1).astype(np.uint8)
    cx, cy, side, size = 120.0, 90.0, 64.0, 32
    mean, std = (0.0, 0.0, 0.0), (1 / 255, 1 / 255, 1 / 255)  # back to pixel values
    p, q = crop_patches(frame, [(cx, cy, side), (cx, cy, side)], [False, True], size=size, mean=mean, std=std)
    j = np.arange(size)
    want_x = cx + (j + 0.5 - size / 2) * side / size - 0.5  # frame pixel centres sit at +0.5
    want_y = cy + (j + 0.5 - size / 2) * side / size - 0.5
    assert np.allclose(p[0].numpy(), want_x[None, :], atol=1e-3)
    assert np.allclose(p[1].numpy(), want_y[:, None], atol=1e-3)
    assert np.allclose(q[0].numpy(), want_x[None, ::-1], atol=1e-3)  # mirrored about the centre
    assert np.allclose(q[1].numpy(), p[1].numpy())
    # outside the frame: zeros (before normalisation)
    edge = crop_patches(frame, [(0.0, 0.0, 64.0)], [False], size=size, mean=mean, std=std)[0]
    assert float(edge[:, 0, 0].abs().max()) == 0.0
    # the patch's side: the box widened to 192:256, times rescale
    assert patch_box((0, 0, 30, 100)) == (15.0, 50.0, 200.0)
    assert patch_box((0, 0, 120, 100), rescale=1.0) == pytest.approx((60.0, 50.0, 160.0))


def test_wilor_needs_the_users_own_files_and_package(tmp_path):
    files = {k: tmp_path / f"{k}.bin" for k in ("checkpoint", "config", "detector", "mano")}
    with pytest.raises(FileNotFoundError, match="WiLoR checkpoint: no file"):
        WiLoR(**files)
    for f in files.values():
        f.write_bytes(b"x")
    try:
        import wilor  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="github.com/rolpotamias/WiLoR"):
            WiLoR(**files)
    else:  # pragma: no cover - a machine with WiLoR installed
        pytest.skip("WiLoR is installed here: its real weights are the user's")
