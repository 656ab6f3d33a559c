"""gala_exp.geometry.rotations against scipy.spatial.transform.Rotation (and numpy's QR for Gram-Schmidt)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gala_exp.geometry import rotations as rot


def _random(n: int, seed: int) -> Rotation:
    return Rotation.random(n, random_state=seed)


def _near_pi(n: int, seed: int, offset: float) -> Rotation:
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return Rotation.from_rotvec(axis * (np.pi - offset))


def _t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=torch.float64)


def test_rotvec_to_matrix_matches_scipy():
    rv = np.concatenate([_random(200, 0).as_rotvec(), np.zeros((1, 3)), np.full((1, 3), 1e-7),
                         _near_pi(20, 1, 1e-9).as_rotvec()])
    ours = rot.rotvec_to_matrix(_t(rv)).numpy()
    np.testing.assert_allclose(ours, Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)


@pytest.mark.parametrize("case", ["random", "tiny", "near_pi", "exact_pi_axis"])
def test_matrix_to_rotvec_matches_scipy(case):
    if case == "random":
        r = _random(500, 2)
    elif case == "tiny":
        r = Rotation.from_rotvec(np.random.default_rng(3).normal(size=(50, 3)) * 1e-9)
    elif case == "near_pi":
        r = _near_pi(100, 4, 1e-6)
    else:  # a half-turn about a coordinate axis: the axis sign is arbitrary, compare the rotations
        r = Rotation.from_rotvec(np.eye(3) * np.pi)
    ours = rot.matrix_to_rotvec(_t(r.as_matrix())).numpy()
    angle = np.linalg.norm(ours, axis=1)
    assert np.all(angle <= np.pi + 1e-12)
    if case == "exact_pi_axis":
        np.testing.assert_allclose(Rotation.from_rotvec(ours).as_matrix(), r.as_matrix(), atol=1e-12)
    else:
        np.testing.assert_allclose(ours, r.as_rotvec(), atol=1e-9 if case == "near_pi" else 1e-12)


def test_quaternion_round_trip_matches_scipy():
    r = _random(300, 5)
    q_ours = rot.matrix_to_quaternion(_t(r.as_matrix())).numpy()
    q_ref = r.as_quat()[:, [3, 0, 1, 2]]  # scipy is scalar-last
    q_ref = np.where(q_ref[:, :1] < 0, -q_ref, q_ref)
    np.testing.assert_allclose(q_ours, q_ref, atol=1e-12)
    assert np.all(q_ours[:, 0] >= 0)
    np.testing.assert_allclose(rot.quaternion_to_matrix(_t(q_ref)).numpy(), r.as_matrix(), atol=1e-12)
    # quaternion_to_rotvec also accepts the w < 0 double cover
    np.testing.assert_allclose(rot.quaternion_to_rotvec(_t(-q_ref)).numpy(), r.as_rotvec(), atol=1e-12)


def test_rot6d_is_gram_schmidt_of_two_columns():
    """Reference: the Q factor of numpy's QR of [a1 a2] with positive diagonal is Gram-Schmidt; b3 = b1 x b2."""
    rng = np.random.default_rng(6)
    a = rng.normal(size=(100, 6))
    ours = rot.rot6d_to_matrix(_t(a)).numpy()
    for i in range(a.shape[0]):
        q, r = np.linalg.qr(np.stack([a[i, :3], a[i, 3:]], axis=1))
        q = q * np.sign(np.diag(r))
        ref = np.column_stack([q[:, 0], q[:, 1], np.cross(q[:, 0], q[:, 1])])
        np.testing.assert_allclose(ours[i], ref, atol=1e-12)
    rows = rot.rot6d_to_matrix(_t(a), layout="rows").numpy()
    np.testing.assert_allclose(rows, np.swapaxes(ours, 1, 2), atol=1e-12)


def test_rot6d_round_trip_and_scipy_matrices():
    r = _random(50, 7)
    R = _t(r.as_matrix())
    d6 = rot.matrix_to_rot6d(R)
    np.testing.assert_allclose(d6[:, :3].numpy(), r.as_matrix()[:, :, 0], atol=0)
    np.testing.assert_allclose(rot.rot6d_to_matrix(d6).numpy(), r.as_matrix(), atol=1e-12)
    np.testing.assert_allclose(rot.rot6d_to_matrix(rot.matrix_to_rot6d(R, layout="rows"), layout="rows").numpy(),
                               r.as_matrix(), atol=1e-12)


def test_rot6d_degenerate_is_identity_and_invalid_never_nan():
    d6 = torch.tensor([[0.0] * 6, [1, 0, 0, 2, 0, 0], [float("nan"), 0, 0, 0, 1, 0], [1, 0, 0, 0, 1, 0]],
                      dtype=torch.float64)
    R, valid = rot.rot6d_to_matrix(d6, return_valid=True)
    assert valid.tolist() == [False, False, False, True]
    assert torch.isfinite(R).all()
    np.testing.assert_allclose(R.numpy(), np.broadcast_to(np.eye(3), (4, 3, 3)), atol=0)


def test_relative_rotvec_and_geodesic_angle():
    a, b = _random(100, 8), _random(100, 9)
    Ra, Rb = _t(a.as_matrix()), _t(b.as_matrix())
    np.testing.assert_allclose(rot.relative_rotvec(Ra, Rb).numpy(), (a.inv() * b).as_rotvec(), atol=1e-12)
    np.testing.assert_allclose(rot.geodesic_angle(Ra, Rb).numpy(), (a.inv() * b).magnitude(), atol=1e-12)
    # small angles keep their digits (acos of the trace would not)
    c = b * Rotation.from_rotvec([1e-8, 0, 0])
    np.testing.assert_allclose(rot.geodesic_angle(Rb, _t(c.as_matrix())).numpy(), 1e-8, rtol=1e-6)


def test_gradients_finite_at_identity_and_batched_shapes():
    v = torch.zeros(4, 5, 3, dtype=torch.float64, requires_grad=True)
    R = rot.rotvec_to_matrix(v)
    assert R.shape == (4, 5, 3, 3)
    out = rot.matrix_to_rotvec(R)
    assert out.shape == (4, 5, 3)
    out.sum().backward()
    assert torch.isfinite(v.grad).all()
    np.testing.assert_allclose(v.grad.numpy(), 1.0, atol=1e-9)  # log(exp(v)) = v near 0


def test_float32_accuracy():
    r = _random(200, 10)
    ours = rot.matrix_to_rotvec(torch.as_tensor(r.as_matrix(), dtype=torch.float32))
    assert ours.dtype == torch.float32
    np.testing.assert_allclose(ours.numpy(), r.as_rotvec(), atol=2e-5)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        rot.rot6d_to_matrix(torch.zeros(3, 5))
    with pytest.raises(ValueError, match="layout"):
        rot.matrix_to_rot6d(torch.eye(3), layout="diag")
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        rot.matrix_to_rotvec(torch.zeros(3, 4))


def test_euler_convention_matches_scipy():
    angles = torch.tensor([[0.3, -0.2, 0.7], [-1.0, 0.5, 0.1]], dtype=torch.float64)
    ref = Rotation.from_euler("xyz", angles.numpy()).as_matrix()
    np.testing.assert_allclose(rot.euler_xyz_to_matrix(angles).numpy(), ref, atol=1e-14)
