"""Pair-consistent augmentation (Table VI), checked with Procrustes fits and scipy's Euler angles."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gala_exp.geometry.augment import PairAugment


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares similarity (R, s, t) with dst ≈ s R src + t (Umeyama 1991)."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    U, S, Vt = np.linalg.svd(xd.T @ xs / len(src))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = np.trace(np.diag(S) @ D) / (xs**2).sum(1).mean()
    return R, s, mu_d - s * R @ mu_s


def test_start_and_goal_share_one_transform_per_sample_and_hand():
    gen = torch.Generator().manual_seed(0)
    pts = torch.randn(4, 2, 2, 64, 3, generator=gen, dtype=torch.float64)
    out = PairAugment()(pts, generator=torch.Generator().manual_seed(1))
    fits = {}
    for b in range(4):
        for h in range(2):
            R, s, t = umeyama(pts[b, 0, h].numpy(), out[b, 0, h].numpy())
            # The start's transform maps the goal exactly too.
            np.testing.assert_allclose(s * pts[b, 1, h].numpy() @ R.T + t, out[b, 1, h].numpy(), atol=1e-10)
            assert np.linalg.det(R) > 0
            fits[b, h] = (R, s, t)
    # ... and each (sample, hand) has its own.
    assert not np.allclose(fits[0, 0][0], fits[0, 1][0])
    assert not np.allclose(fits[0, 0][0], fits[1, 0][0])


def test_sampled_ranges_match_table_vi():
    aug = PairAugment(rot_deg=5.0, scale=(0.97, 1.03), trans=0.01)
    R, s, t = aug.sample(2000, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    assert R.shape == (2000, 2, 3, 3) and s.shape == (2000, 2) and t.shape == (2000, 2, 3)
    Rn = R.reshape(-1, 3, 3).numpy()
    np.testing.assert_allclose(Rn @ Rn.transpose(0, 2, 1), np.broadcast_to(np.eye(3), Rn.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(Rn), 1.0, atol=1e-12)
    euler = Rotation.from_matrix(Rn).as_euler("xyz", degrees=True)  # extrinsic x, then y, then z
    assert np.abs(euler).max() <= 5.0 + 1e-9
    assert (euler.max(0) > 4.9).all() and (euler.min(0) < -4.9).all()  # spread over the whole range
    # Uniform angles: each axis' mean is ~0 and its std ~ 5/√3.
    np.testing.assert_allclose(euler.std(0), 5 / np.sqrt(3), rtol=0.05)
    assert s.min() >= 0.97 and s.max() <= 1.03 and s.min() < 0.971 and s.max() > 1.029
    assert t.abs().max() <= 0.01 and (t.reshape(-1, 3).max(0).values > 0.0099).all()
    assert (t.reshape(-1, 3).min(0).values < -0.0099).all()


def test_masked_clouds_stay_exactly_zero():
    gen = torch.Generator().manual_seed(2)
    pts = torch.randn(3, 2, 2, 32, 3, generator=gen)
    mask = torch.tensor(
        [[[True, False], [True, True]], [[False, False], [False, False]], [[True, True], [False, True]]]
    )
    pts[~mask] = 0.0
    out = PairAugment()(pts, mask, generator=gen)
    assert (out[~mask] == 0).all()
    assert (out[mask] != pts[mask]).any(dim=-1).all()  # every valid point moved


def test_seeded_determinism():
    pts = torch.randn(2, 2, 2, 16, 3)
    aug = PairAugment()
    a = aug(pts, generator=torch.Generator().manual_seed(5))
    b = aug(pts, generator=torch.Generator().manual_seed(5))
    c = aug(pts, generator=torch.Generator().manual_seed(6))
    assert torch.equal(a, b) and not torch.allclose(a, c)
    assert a.dtype == pts.dtype


def test_distances_scale_exactly_by_s():
    gen = torch.Generator().manual_seed(3)
    pts = torch.randn(5, 2, 2, 40, 3, generator=gen, dtype=torch.float64)
    aug = PairAugment()
    R, s, t = aug.sample(5, 2, dtype=torch.float64, generator=gen)
    out = aug.apply(pts, R, s, t)
    d_in = torch.cdist(pts, pts, compute_mode="donot_use_mm_for_euclid_dist")
    d_out = torch.cdist(out, out, compute_mode="donot_use_mm_for_euclid_dist")
    torch.testing.assert_close(d_out, s[:, None, :, None, None] * d_in, atol=1e-12, rtol=1e-12)
    # x' = s R x + t point by point, with the same (R, s, t) for start and goal.
    expected = torch.einsum("bhij,bthnj->bthni", R, pts) * s[:, None, :, None, None] + t[:, None, :, None]
    torch.testing.assert_close(out, expected)


def test_identity_settings_change_nothing():
    pts = torch.randn(2, 2, 2, 8, 3)
    out = PairAugment(rot_deg=0.0, scale=(1.0, 1.0), trans=0.0)(pts, generator=torch.Generator().manual_seed(0))
    assert torch.equal(out, pts)


def test_apply_accepts_extra_point_dims():
    pts = torch.randn(2, 2, 2, 3, 4, 3)
    aug = PairAugment()
    R, s, t = aug.sample(2, 2, generator=torch.Generator().manual_seed(0))
    out = aug.apply(pts, R, s, t)
    torch.testing.assert_close(out.reshape(2, 2, 2, 12, 3), aug.apply(pts.reshape(2, 2, 2, 12, 3), R, s, t))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"rot_deg": -1.0}, "rot_deg"),
        ({"rot_deg": float("nan")}, "rot_deg"),
        ({"scale": (1.03, 0.97)}, "scale"),
        ({"scale": (0.0, 1.0)}, "scale"),
        ({"scale": 1.0}, "scale"),
        ({"trans": -0.01}, "trans"),
        ({"trans": "0.01"}, "trans"),
    ],
)
def test_constructor_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PairAugment(**kwargs)


def test_call_validation():
    aug = PairAugment()
    with pytest.raises(ValueError, match="B, 2, H, N, 3"):
        aug(torch.zeros(2, 3, 2, 8, 3))
    with pytest.raises(ValueError, match="mask"):
        aug(torch.zeros(2, 2, 2, 8, 3), torch.ones(2, 2, dtype=torch.bool))
