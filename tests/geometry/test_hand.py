"""Eq. 15-16 palm frame, canonicalisation and keypoint layouts, against hand-computed geometry."""

import math

import numpy as np
import pytest
import torch

from gala_exp.geometry.hand import (
    AXIS_CONVENTION,
    FINGERTIP_INDICES,
    MANO_KEYPOINT_NAMES,
    MANO_TIP_VERTEX_IDS,
    MANO_TO_OPENPOSE,
    MCP_INDICES,
    OPENPOSE_KEYPOINT_NAMES,
    WRIST,
    canonicalize,
    mano_to_openpose,
    palm_frame,
)


def random_rotation(gen: torch.Generator, batch: int = 1, dtype=torch.float64) -> torch.Tensor:
    """(batch, 3, 3) rotations from the QR decomposition of Gaussian matrices, det fixed to +1."""
    q, r = torch.linalg.qr(torch.randn(batch, 3, 3, generator=gen, dtype=dtype))
    q = q * torch.sign(torch.diagonal(r, dim1=-2, dim2=-1))[..., None, :]
    q[torch.det(q) < 0, :, 0] *= -1
    return q


def table_hand(side: str) -> torch.Tensor:
    """A hand lying palm down on a table (world z up), fingers along world +y.

    Right hand: thumb towards world -x (seen from above, a right hand palm down has its thumb on the left).
    The left hand is its mirror image (x -> -x). Keypoints in OpenPose order, centimetres.
    """
    kp = np.zeros((21, 3))
    # Finger MCP rows at y = 9, from the thumb side (index) to the pinky, at x = -3, -1, 1, 3 for a right hand.
    for finger, (x, length) in enumerate(zip((-3.0, -1.0, 1.0, 3.0), (7.0, 8.0, 7.5, 6.0))):
        base = 5 + 4 * finger
        for j in range(4):
            kp[base + j] = (x * (1 + 0.05 * j), 9.0 + length * j / 3, 0.5 - 0.1 * j)
    kp[1:5] = [(-2.0, 2.0, 0.0), (-4.0, 4.0, 0.2), (-5.5, 6.0, 0.3), (-6.5, 8.0, 0.3)]  # thumb, on -x
    if side == "left":
        kp[:, 0] *= -1
    return torch.tensor(kp)


def random_hands(gen: torch.Generator, batch: int) -> torch.Tensor:
    """Perturbed table hands under random rigid motions: realistic, non-degenerate, any orientation."""
    kp = table_hand("right")[None] + 0.5 * torch.randn(batch, 21, 3, generator=gen, dtype=torch.float64)
    Q = random_rotation(gen, batch)
    t = 10 * torch.randn(batch, 1, 3, generator=gen, dtype=torch.float64)
    return kp @ Q.transpose(-1, -2) + t


# --- layouts ---------------------------------------------------------------------------------------------------


def test_openpose_layout_names():
    names = OPENPOSE_KEYPOINT_NAMES
    assert len(names) == 21 and len(set(names)) == 21
    assert names[WRIST] == "wrist"
    assert [names[i] for i in MCP_INDICES] == ["index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp"]
    assert [names[i] for i in FINGERTIP_INDICES] == [f"{f}_tip" for f in ("thumb", "index", "middle", "ring", "pinky")]
    # Each finger's four points are contiguous, base to tip, thumb first.
    for k, finger in enumerate(("thumb", "index", "middle", "ring", "pinky")):
        assert all(n.startswith(finger) for n in names[1 + 4 * k : 5 + 4 * k])


def test_mano_layout_and_mapping():
    assert len(MANO_KEYPOINT_NAMES) == 21 and len(set(MANO_KEYPOINT_NAMES)) == 21
    # MANO's kinematic order: index, middle, pinky, ring, thumb; then tips thumb, index, middle, ring, pinky.
    assert [MANO_KEYPOINT_NAMES[i].split("_")[0] for i in (1, 4, 7, 10, 13)] == [
        "index", "middle", "pinky", "ring", "thumb"]
    assert MANO_KEYPOINT_NAMES[16:] == tuple(f"{f}_tip" for f in ("thumb", "index", "middle", "ring", "pinky"))
    assert len(MANO_TIP_VERTEX_IDS) == 5 and all(0 <= v < 778 for v in MANO_TIP_VERTEX_IDS)
    assert sorted(MANO_TO_OPENPOSE) == list(range(21))
    for i, name in enumerate(OPENPOSE_KEYPOINT_NAMES):
        assert MANO_KEYPOINT_NAMES[MANO_TO_OPENPOSE[i]] == name


def test_mano_to_openpose_reorders_points():
    # Encode each MANO slot's identity in the coordinates, then check where it lands.
    mano = torch.arange(21, dtype=torch.float32)[:, None].repeat(2, 1, 3).reshape(2, 21, 3)
    op = mano_to_openpose(mano)
    assert op.shape == (2, 21, 3)
    for i, name in enumerate(OPENPOSE_KEYPOINT_NAMES):
        assert MANO_KEYPOINT_NAMES[int(op[0, i, 0])] == name
    np.testing.assert_array_equal(mano_to_openpose(mano.numpy()), op.numpy())
    with pytest.raises(ValueError, match="21"):
        mano_to_openpose(torch.zeros(16, 3))


# --- palm frame ------------------------------------------------------------------------------------------------


def test_palm_frame_orthonormal_on_random_hands():
    gen = torch.Generator().manual_seed(0)
    kp = random_hands(gen, 256)
    R, origin, valid = palm_frame(kp)
    assert valid.all()
    eye = torch.eye(3, dtype=kp.dtype)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, eye.expand_as(R), atol=1e-12, rtol=0)
    torch.testing.assert_close(torch.det(R), torch.ones(256, dtype=kp.dtype), atol=1e-12, rtol=0)
    torch.testing.assert_close(origin, kp[:, 0])


def test_palm_frame_arbitrary_leading_dims():
    gen = torch.Generator().manual_seed(1)
    kp = random_hands(gen, 12).reshape(3, 2, 2, 21, 3).float()
    R, origin, valid = palm_frame(kp)
    assert R.shape == (3, 2, 2, 3, 3) and origin.shape == (3, 2, 2, 3) and valid.shape == (3, 2, 2)
    R_flat, _, _ = palm_frame(kp.reshape(12, 21, 3))
    torch.testing.assert_close(R.reshape(12, 3, 3), R_flat)


def _hand_with_mcps(wrist, idx, mid, ring, pky) -> torch.Tensor:
    kp = torch.randn(21, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)  # irrelevant points
    kp[0], kp[5], kp[9], kp[13], kp[17] = (torch.tensor(v, dtype=torch.float64) for v in (wrist, idx, mid, ring, pky))
    return kp


def test_palm_frame_known_geometry_tilted_palm():
    # MCP mean (0, 2, 0) -> ỹ = +y. idx - pky = (2, 0, 2) -> x̃ = (1, 0, 1)/√2.
    # z = x̃ × ỹ = (-1, 0, 1)/√2;  x = ỹ × z = (1, 0, 1)/√2;  y = z × x = (0, 1, 0).
    kp = _hand_with_mcps((0, 0, 0), (1, 2, 1), (0.3, 2, 0.2), (-0.3, 2, -0.2), (-1, 2, -1))
    R, origin, valid = palm_frame(kp)
    h = 1 / math.sqrt(2)
    expected = torch.tensor([[h, 0, -h], [0, 1, 0], [h, 0, h]], dtype=torch.float64)  # columns x, y, z
    assert bool(valid)
    torch.testing.assert_close(R, expected, atol=1e-12, rtol=0)
    torch.testing.assert_close(origin, torch.zeros(3, dtype=torch.float64))


def test_palm_frame_known_geometry_skewed_mcp_line():
    # x̃ = (1, 1, 0)/√2 is 45° off ỹ = +y: eq. 16 keeps y = ỹ exactly and orthogonalises x, so R = I.
    # The wrist is moved to (5, -1, 2) and the MCPs with it.
    w = np.array([5.0, -1.0, 2.0])
    kp = _hand_with_mcps(w, w + (1, 3, 0), w + (0.5, 2.2, 0), w + (-0.5, 1.8, 0), w + (-1, 1, 0))
    R, origin, valid = palm_frame(kp)
    assert bool(valid)
    torch.testing.assert_close(R, torch.eye(3, dtype=torch.float64), atol=1e-12, rtol=0)
    torch.testing.assert_close(origin, torch.tensor(w))
    local = canonicalize(kp, kp)
    torch.testing.assert_close(local[5], torch.tensor([1.0, 3.0, 0.0], dtype=torch.float64))


# --- axis convention: the sign claims of AXIS_CONVENTION's documentation ------------------------------------------


def test_axis_convention_default_identity():
    assert AXIS_CONVENTION.dtype == torch.float32
    torch.testing.assert_close(AXIS_CONVENTION, torch.eye(3))


@pytest.mark.parametrize("side, palm_sign", [("right", +1.0), ("left", -1.0)])
def test_axis_signs_for_hand_on_table(side, palm_sign):
    kp = table_hand(side)
    local = canonicalize(kp, kp)
    R, _, valid = palm_frame(kp)
    assert bool(valid)
    # Fingers along +y: every fingertip and MCP is at positive y.
    assert (local[list(FINGERTIP_INDICES) + list(MCP_INDICES), 1] > 0).all()
    # Thumb side is +x for both hands; the pinky side is -x.
    assert (local[1:5, 0] > 0).all() and local[5, 0] > 0 and local[17, 0] < 0
    # The palm faces the table (world -z); in canonical axes that normal is +z (right) / -z (left).
    palm_normal_world = torch.tensor([0.0, 0.0, -1.0], dtype=torch.float64)
    palm_normal_local = R.T @ palm_normal_world
    assert palm_normal_local[2] * palm_sign > 0.99


def test_mirroring_flips_only_canonical_z():
    gen = torch.Generator().manual_seed(4)
    kp = random_hands(gen, 32)
    pts = kp[:, :1] + 3 * torch.randn(32, 100, 3, generator=gen, dtype=torch.float64)
    S = torch.diag(torch.tensor([-1.0, 1.0, 1.0], dtype=torch.float64))
    local = canonicalize(pts, kp)
    mirrored = canonicalize(pts @ S, kp @ S)
    torch.testing.assert_close(mirrored, local * torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))


# --- canonicalize ----------------------------------------------------------------------------------------------


def test_canonicalize_invariant_to_rigid_motion():
    gen = torch.Generator().manual_seed(5)
    kp = random_hands(gen, 64).float()
    pts = kp[:, :1] + 5 * torch.randn(64, 200, 3, generator=gen)
    Q = random_rotation(gen, 64).float()
    t = 20 * torch.randn(64, 1, 3, generator=gen)
    a = canonicalize(pts, kp)
    b = canonicalize(pts @ Q.transpose(-1, -2) + t, kp @ Q.transpose(-1, -2) + t)
    torch.testing.assert_close(b, a, atol=1e-4, rtol=1e-5)  # float32, coordinates up to ~30 cm


def test_canonicalize_matches_explicit_formula_with_convention():
    gen = torch.Generator().manual_seed(6)
    kp = random_hands(gen, 8)
    pts = torch.randn(8, 50, 3, generator=gen, dtype=torch.float64)
    C = random_rotation(gen, 1)[0]
    R, origin, _ = palm_frame(kp)
    expected = torch.einsum("ij,bkj,bnk->bni", C, R, pts - origin[:, None])  # C R^T (p - w), point by point
    torch.testing.assert_close(canonicalize(pts, kp, C), expected)
    # Broadcasting: one hand's frame applied to a (2, N, 3) stack of clouds.
    out = canonicalize(pts[:2], kp[0])
    torch.testing.assert_close(out[1], canonicalize(pts[1], kp[0]))


def test_canonicalize_keypoints_of_table_hand():
    kp = table_hand("right")
    local, valid = canonicalize(kp, kp, return_valid=True)
    assert bool(valid)
    torch.testing.assert_close(local[0], torch.zeros(3, dtype=torch.float64))
    # Lengths are preserved.
    torch.testing.assert_close(local.norm(dim=-1), (kp - kp[0]).norm(dim=-1))


def _degenerate_hands() -> dict[str, torch.Tensor]:
    good = table_hand("right")
    cases = {"all_zero": torch.zeros(21, 3, dtype=torch.float64)}
    same = good.clone()
    same[list(MCP_INDICES)] = same[0].clone()  # every MCP on the wrist: k̄ - w = 0
    cases["mcps_on_wrist"] = same
    idx_on_pky = good.clone()
    idx_on_pky[5] = idx_on_pky[17]  # x̃ undefined
    cases["index_on_pinky"] = idx_on_pky
    collinear = good.clone()
    d = torch.tensor([0.3, 0.9, -0.2], dtype=torch.float64)
    for k, s in zip(MCP_INDICES, (4.0, 3.0, 2.0, 1.0)):
        collinear[k] = collinear[0] + s * d  # wrist and MCPs on one line: x̃ ∥ ỹ
    cases["collinear"] = collinear
    nan = good.clone()
    nan[12, 1] = float("nan")  # a fingertip: not used by eq. 16, but the reconstruction is broken
    cases["nan"] = nan
    inf = good.clone()
    inf[0, 2] = float("inf")
    cases["inf"] = inf
    return cases


@pytest.mark.parametrize("case", list(_degenerate_hands()))
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_degenerate_hands_invalid_zero_and_finite_gradients(case, dtype):
    bad = _degenerate_hands()[case].to(dtype)
    good = table_hand("left").to(dtype)
    kp = torch.stack((good, bad)).requires_grad_(True)
    pts = (kp[:, :1].detach() + torch.randn(2, 64, 3, dtype=dtype)).requires_grad_(True)
    R, origin, valid = palm_frame(kp)
    assert valid.tolist() == [True, False]
    torch.testing.assert_close(R[1], torch.eye(3, dtype=dtype))
    torch.testing.assert_close(origin[1], torch.zeros(3, dtype=dtype))
    local, valid2 = canonicalize(pts, kp, return_valid=True)
    assert valid2.tolist() == [True, False]
    assert torch.isfinite(local).all()
    assert (local[1] == 0).all()
    torch.testing.assert_close(local[0], canonicalize(pts[0].detach(), good))  # the valid hand is unaffected
    (local.pow(2).sum() + R.sum() + origin.sum()).backward()
    assert torch.isfinite(kp.grad).all() and torch.isfinite(pts.grad).all()
    assert (kp.grad[1] == 0).all() and (pts.grad[1] == 0).all()
    assert kp.grad[0].abs().sum() > 0


def test_nan_point_invalidates_hand():
    kp = table_hand("right")
    pts = torch.randn(2, 10, 3, dtype=torch.float64)
    pts[1, 3, 0] = float("nan")
    local, valid = canonicalize(pts, kp, return_valid=True)
    assert valid.tolist() == [True, False]
    assert (local[1] == 0).all() and torch.isfinite(local).all()


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="21, 3"):
        palm_frame(torch.zeros(2, 20, 3))
    with pytest.raises(ValueError, match="N, 3"):
        canonicalize(torch.zeros(2, 5, 2), torch.zeros(2, 21, 3))
    with pytest.raises(ValueError, match="convention"):
        canonicalize(torch.zeros(5, 3), torch.zeros(21, 3), torch.eye(4))
