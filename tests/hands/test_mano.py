"""The MANO layer against closed forms and an independent per-vertex reference (scipy's rotations, a loop over the
kinematic tree), on a MANO-format file the test writes (MANO's fields and shapes; the real file is licensed)."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gala_exp.geometry.hand import MANO_TIP_VERTEX_IDS, OPENPOSE_KEYPOINT_NAMES
from gala_exp.hands.mano import MANO_PARENTS, ManoModel, rodrigues
from gala_exp.synth.releases import write_mano_model


@pytest.fixture(scope="module")
def model_file(tmp_path_factory):
    return write_mano_model(tmp_path_factory.mktemp("mano") / "MANO_RIGHT.pkl", seed=3)


@pytest.fixture(scope="module")
def raw(model_file):
    with open(model_file, "rb") as fh:
        d = pickle.load(fh, encoding="latin1")
    d["J_regressor"] = d["J_regressor"].toarray()
    return d


def _reference(raw, full_pose, beta, transl, flat=True):
    """One vertex at a time: scipy's rotation vectors, the tree walked joint by joint."""
    v_shaped = raw["v_template"] + raw["shapedirs"] @ beta
    joints = raw["J_regressor"] @ v_shaped
    pose = full_pose.copy()
    if not flat:
        pose[3:] += raw["hands_mean"]
    rots = Rotation.from_rotvec(pose.reshape(16, 3)).as_matrix()
    feat = np.concatenate([(rots[k] - np.eye(3)).ravel() for k in range(1, 16)])
    v_posed = v_shaped + raw["posedirs"] @ feat
    world = [None] * 16
    for k in range(16):
        local = np.eye(4)
        local[:3, :3] = rots[k]
        local[:3, 3] = joints[k] - (joints[MANO_PARENTS[k]] if k else 0)
        world[k] = local if k == 0 else world[MANO_PARENTS[k]] @ local
    out = np.zeros_like(v_posed)
    for i in range(len(v_posed)):
        m = np.zeros((4, 4))
        for k in range(16):
            rest = np.eye(4)
            rest[:3, 3] = -joints[k]
            m += raw["weights"][i, k] * (world[k] @ rest)
        out[i] = (m @ np.append(v_posed[i], 1.0))[:3]
    return out + transl, np.stack([w[:3, 3] for w in world]) + transl


def test_rodrigues_matches_scipy_and_is_exact_at_zero():
    rv = torch.tensor(np.random.default_rng(0).normal(0, 1.5, (50, 3)))
    np.testing.assert_allclose(rodrigues(rv).numpy(), Rotation.from_rotvec(rv.numpy()).as_matrix(), atol=1e-12)
    tiny = torch.tensor([[0.0, 0.0, 0.0], [1e-9, -2e-9, 0.0]], dtype=torch.float64)
    np.testing.assert_allclose(rodrigues(tiny).numpy(), Rotation.from_rotvec(tiny.numpy()).as_matrix(), atol=1e-15)
    z = torch.zeros(1, 3, dtype=torch.float64, requires_grad=True)
    rodrigues(z).sum().backward()
    assert torch.isfinite(z.grad).all()


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_posed_hand_equals_the_per_vertex_reference(model_file, raw, seed):
    rng = np.random.default_rng(seed)
    pose = rng.normal(0, 0.5, 48)
    beta = rng.normal(0, 1, 10)
    transl = rng.normal(0, 0.3, 3)
    for flat in (True, False):
        mano = ManoModel.load(model_file, flat_hand_mean=flat)
        out = mano(torch.tensor(pose[None, :3]), torch.tensor(pose[None, 3:]), torch.tensor(beta[None]),
                   torch.tensor(transl[None]))
        want_v, want_j = _reference(raw, pose, beta, transl, flat=flat)
        np.testing.assert_allclose(out["vertices"][0].numpy(), want_v, atol=1e-10)
        np.testing.assert_allclose(out["joints"][0].numpy(), want_j, atol=1e-10)


def test_closed_forms_rest_shape_and_global_rotation(model_file, raw):
    mano = ManoModel.load(model_file)
    z3, z45 = torch.zeros(1, 3, dtype=torch.float64), torch.zeros(1, 45, dtype=torch.float64)
    rest = mano(z3, z45)
    np.testing.assert_allclose(rest["vertices"][0].numpy(), raw["v_template"], atol=1e-12)
    np.testing.assert_allclose(rest["joints"][0].numpy(), raw["J_regressor"] @ raw["v_template"], atol=1e-12)
    beta = np.random.default_rng(1).normal(0, 1, 10)
    shaped = mano(z3, z45, torch.tensor(beta[None]))["vertices"][0].numpy()
    np.testing.assert_allclose(shaped - raw["v_template"], raw["shapedirs"] @ beta, atol=1e-12)  # linear in β
    # a global rotation alone (finger poses 0: no pose blend shapes) turns the rest hand rigidly about the wrist joint
    rv = np.array([0.3, -1.1, 0.7])
    rot = mano(torch.tensor(rv[None]), z45)["vertices"][0].numpy()
    j0 = raw["J_regressor"][0] @ raw["v_template"]
    np.testing.assert_allclose(rot, (raw["v_template"] - j0) @ Rotation.from_rotvec(rv).as_matrix().T + j0, atol=1e-12)


def test_pca_pose_is_the_components_combination(model_file, raw):
    mano = ManoModel.load(model_file, flat_hand_mean=False)
    c = torch.tensor(np.random.default_rng(2).normal(0, 1, (3, 6)))
    want = c.numpy() @ raw["hands_components"][:6] + raw["hands_mean"]
    np.testing.assert_allclose(mano.full_pose(c, pca=True).numpy(), want, atol=1e-12)
    z3 = torch.zeros(3, 3, dtype=torch.float64)
    a = mano(z3, c, pca=True)["vertices"]
    b = ManoModel.load(model_file, flat_hand_mean=True)(z3, torch.tensor(want))["vertices"]
    torch.testing.assert_close(a, b)


def test_keypoints_are_joints_and_tip_vertices_in_openpose_order(model_file):
    mano = ManoModel.load(model_file)
    rng = np.random.default_rng(5)
    out = mano(torch.tensor(rng.normal(0, 1, (4, 3))), torch.tensor(rng.normal(0, 0.4, (4, 45))))
    kp, j, v = out["keypoints"], out["joints"], out["vertices"]
    names = OPENPOSE_KEYPOINT_NAMES
    torch.testing.assert_close(kp[:, names.index("wrist")], j[:, 0])
    torch.testing.assert_close(kp[:, names.index("index_mcp")], j[:, 1])
    torch.testing.assert_close(kp[:, names.index("thumb_cmc")], j[:, 13])
    torch.testing.assert_close(kp[:, names.index("pinky_dip")], j[:, 9])
    torch.testing.assert_close(kp[:, names.index("ring_pip")], j[:, 11])
    for finger, vid in zip(("thumb", "index", "middle", "ring", "pinky"), MANO_TIP_VERTEX_IDS):
        torch.testing.assert_close(kp[:, names.index(f"{finger}_tip")], v[:, vid])


def test_bad_files_and_inputs_fail_clearly(tmp_path, model_file, raw):
    with pytest.raises(FileNotFoundError, match="licensed"):
        ManoModel.load(tmp_path / "MANO_RIGHT.pkl")
    with pytest.raises(ValueError, match="side"):
        p = tmp_path / "hand.pkl"
        p.write_bytes(model_file.read_bytes())
        ManoModel.load(p)
    bad = dict(raw)
    bad.pop("posedirs")
    p = tmp_path / "MANO_LEFT.pkl"
    with open(p, "wb") as fh:
        pickle.dump(bad, fh)
    with pytest.raises(ValueError, match="posedirs"):
        ManoModel.load(p)
    bad = dict(raw, kintree_table=np.array([[0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], list(range(16))]))
    with open(p, "wb") as fh:
        pickle.dump(bad, fh)
    with pytest.raises(ValueError, match="parents"):
        ManoModel.load(p)
    # a chumpy-pickled file without chumpy installed: one clear message
    p.write_bytes(b"\x80\x02cchumpy.ch\nCh\nq\x00.")  # protocol 2: GLOBAL chumpy.ch Ch, STOP
    with pytest.raises(ValueError, match="chumpy"):
        ManoModel.load(p)
    mano = ManoModel.load(model_file)
    with pytest.raises(ValueError, match="45"):
        mano(torch.zeros(1, 3), torch.zeros(1, 44))
    with pytest.raises(ValueError, match="non-finite"):
        mano(torch.zeros(1, 3), torch.full((1, 45), float("nan")))
