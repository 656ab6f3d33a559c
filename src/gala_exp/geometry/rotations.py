"""Every rotation conversion of the package: 6-D rotations, quaternions, rotation vectors, Euler angles, geodesic
angles.

Pure, batched, device- and dtype-agnostic torch; no NaN anywhere (degenerate input is reported through a
validity mask, never by NaN). Conventions::

    rot6d      (..., 6)  = [R[:, 0], R[:, 1]] — the first two COLUMNS of R (Zhou et al., CVPR 2019), mapped back by
                           Gram-Schmidt: b1 = N(a1), b2 = N(a2 - <b1, a2> b1), b3 = b1 x b2, R = [b1 | b2 | b3].
                           (pytorch3d stores rows instead; pass `layout="rows"` for that.)
    quaternion (..., 4)  = (w, x, y, z), scalar first, unit norm, returned with w >= 0.
    rotvec     (..., 3)  = angle * axis, angle in [0, pi] (scipy's `as_rotvec`), R = exp([v]_x).
    euler xyz  (..., 3)  = (a, b, c) about the fixed x, y, z axes: R = Rz(c) Ry(b) Rx(a) (scipy's "xyz", URDF's rpy).

The log map goes through the quaternion (Shepperd's method picks the best-conditioned of four formulas), so it is
accurate at angles near 0 and near pi, where `acos((tr R - 1) / 2)` loses half its digits.
"""

from __future__ import annotations

import torch

__all__ = [
    "euler_xyz_to_matrix",
    "geodesic_angle",
    "matrix_to_quaternion",
    "matrix_to_rot6d",
    "matrix_to_rotvec",
    "quaternion_to_matrix",
    "quaternion_to_rotvec",
    "relative_rotvec",
    "rot6d_to_matrix",
    "rotvec_to_matrix",
    "skew",
]

_LAYOUTS = ("columns", "rows")


def _check_last(x: torch.Tensor, shape: tuple[int, ...], name: str) -> None:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim < len(shape) or tuple(x.shape[-len(shape):]) != shape or not x.is_floating_point():
        want = "(..., " + ", ".join(map(str, shape)) + ")"
        raise ValueError(f"{name} must be a float tensor of shape {want}, got {x.dtype} {tuple(x.shape)}")


def _normalize(v: torch.Tensor, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``v / |v|`` and ``|v| >= eps`` (last dim); where too short, ``v`` itself (masked by the caller), no NaN."""
    sq = (v * v).sum(dim=-1, keepdim=True)
    ok = (sq >= eps * eps) & torch.isfinite(sq)
    return v / torch.sqrt(torch.where(ok, sq, torch.ones_like(sq))), ok.squeeze(-1)


def skew(v: torch.Tensor) -> torch.Tensor:
    """Cross-product matrices: ``skew(v) @ u == v x u``.  v: (..., 3) -> (..., 3, 3)."""
    _check_last(v, (3,), "v")
    x, y, z = v.unbind(-1)
    o = torch.zeros_like(x)
    return torch.stack([torch.stack([o, -z, y], -1), torch.stack([z, o, -x], -1), torch.stack([-y, x, o], -1)], -2)


# ---------------------------------------------------------------------------------------------------- 6-D rotations
def rot6d_to_matrix(
    d6: torch.Tensor, *, layout: str = "columns", eps: float = 1e-8, return_valid: bool = False
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """6-D rotation representation -> rotation matrix by Gram-Schmidt.

    Args:
        d6: (..., 6) float, two 3-vectors a1 = d6[..., :3], a2 = d6[..., 3:] (need not be orthonormal).
        layout: "columns" (a1, a2 are the first two columns of R; the default) or "rows" (pytorch3d's).
        eps: a1, or a2's component orthogonal to a1, shorter than this is degenerate.
        return_valid: also return the validity mask.

    Returns:
        R: (..., 3, 3), a proper rotation; the identity where the input is degenerate or non-finite.
        valid: (...,) bool, only with ``return_valid``.
    """
    _check_last(d6, (6,), "d6")
    if layout not in _LAYOUTS:
        raise ValueError(f"layout must be one of {_LAYOUTS}, got {layout!r}")
    finite = torch.isfinite(d6).all(dim=-1)
    d6 = torch.where(torch.isfinite(d6), d6, torch.zeros_like(d6))
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1, ok1 = _normalize(a1, eps)
    b2, ok2 = _normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, eps)
    b3 = torch.linalg.cross(b1, b2, dim=-1)
    R = torch.stack((b1, b2, b3), dim=-1 if layout == "columns" else -2)
    valid = finite & ok1 & ok2
    R = torch.where(valid[..., None, None], R, torch.eye(3, dtype=R.dtype, device=R.device).expand_as(R))
    return (R, valid) if return_valid else R


def matrix_to_rot6d(R: torch.Tensor, *, layout: str = "columns") -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> (..., 6): its first two columns (or rows), concatenated."""
    _check_last(R, (3, 3), "R")
    if layout not in _LAYOUTS:
        raise ValueError(f"layout must be one of {_LAYOUTS}, got {layout!r}")
    if layout == "columns":
        return torch.cat((R[..., :, 0], R[..., :, 1]), dim=-1)
    return torch.cat((R[..., 0, :], R[..., 1, :]), dim=-1)


# ---------------------------------------------------------------------------------------------------- quaternions
def matrix_to_quaternion(R: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> unit quaternion (..., 4) (w, x, y, z) with w >= 0.

    Shepperd's method: four expressions, each proportional to q, are formed; the one whose leading term
    (4 q_i^2, i = the largest component) is biggest is normalised, so no near-zero quantity is divided by.
    """
    _check_last(R, (3, 3), "R")
    m = R
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    cand = torch.stack([
        torch.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),  # = 4 w q
        torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),  # = 4 x q
        torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),  # = 4 y q
        torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),  # = 4 z q
    ], dim=-2)  # (..., 4 candidates, 4)
    lead = torch.diagonal(cand, dim1=-2, dim2=-1)  # (..., 4): 4 w^2, 4 x^2, 4 y^2, 4 z^2
    best = lead.argmax(dim=-1, keepdim=True)
    q = torch.gather(cand, -2, best[..., None].expand(*best.shape[:-1], 1, 4)).squeeze(-2)
    q, _ = _normalize(q, 1e-12)  # the chosen candidate has norm >= 1 for a rotation, never degenerate
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Quaternion (..., 4) (w, x, y, z), normalised here -> rotation matrix (..., 3, 3); zero quaternion -> I."""
    _check_last(q, (4,), "q")
    q, ok = _normalize(q, 1e-12)
    q = torch.where(ok[..., None], q, torch.tensor([1.0, 0, 0, 0], dtype=q.dtype, device=q.device).expand_as(q))
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], dim=-2)


def quaternion_to_rotvec(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (..., 4) (w, x, y, z) -> rotation vector (..., 3) with angle in [0, pi].

    angle = 2 atan2(|v|, w) (w made >= 0 first); the factor angle / |v| is replaced by its series
    2/w (1 - |v|^2 / (3 w^2)) for tiny |v|, so the identity maps to 0 with a finite gradient.
    """
    _check_last(q, (4,), "q")
    q = torch.where(q[..., :1] < 0, -q, q)
    w, v = q[..., 0], q[..., 1:]
    s2 = (v * v).sum(-1)
    small = s2 < 1e-12
    s = torch.sqrt(torch.where(small, torch.ones_like(s2), s2))
    w_safe = torch.where(small, w.clamp_min(1e-6), w)
    factor = torch.where(small, 2.0 / w_safe * (1.0 - s2 / (3.0 * w_safe * w_safe)),
                         2.0 * torch.atan2(s, w) / s)
    return factor[..., None] * v


# ---------------------------------------------------------------------------------------------------- rotation vectors
def rotvec_to_matrix(v: torch.Tensor) -> torch.Tensor:
    """Exponential map: rotation vector (..., 3) -> (..., 3, 3), Rodrigues' formula ``I + A K + B K^2`` with
    K = skew(v), A = sin t / t, B = (1 - cos t) / t^2 (Taylor series below t^2 = 1e-8)."""
    _check_last(v, (3,), "v")
    t2 = (v * v).sum(-1)
    small = t2 < 1e-8
    t = torch.sqrt(torch.where(small, torch.ones_like(t2), t2))
    A = torch.where(small, 1.0 - t2 / 6.0, torch.sin(t) / t)
    B = torch.where(small, 0.5 - t2 / 24.0, (1.0 - torch.cos(t)) / torch.where(small, torch.ones_like(t2), t2))
    K = skew(v)
    eye = torch.eye(3, dtype=v.dtype, device=v.device).expand_as(K)
    return eye + A[..., None, None] * K + B[..., None, None] * (K @ K)


def matrix_to_rotvec(R: torch.Tensor) -> torch.Tensor:
    """Logarithm map: rotation matrix (..., 3, 3) -> rotation vector (..., 3), angle in [0, pi] (scipy's
    `Rotation.as_rotvec`; at exactly pi the sign of the axis is arbitrary, as there)."""
    return quaternion_to_rotvec(matrix_to_quaternion(R))


def relative_rotvec(R_a: torch.Tensor, R_b: torch.Tensor) -> torch.Tensor:
    """``log(R_a^T R_b)``: the rotation from frame a to frame b, expressed in frame a.  (..., 3, 3) x2 -> (..., 3)."""
    _check_last(R_a, (3, 3), "R_a")
    _check_last(R_b, (3, 3), "R_b")
    return matrix_to_rotvec(R_a.transpose(-1, -2) @ R_b)


def geodesic_angle(R_a: torch.Tensor, R_b: torch.Tensor) -> torch.Tensor:
    """Geodesic distance on SO(3), the angle of ``R_a^T R_b`` in [0, pi] radians.  (..., 3, 3) x2 -> (...,)."""
    q = matrix_to_quaternion(R_a.transpose(-1, -2) @ R_b)
    return 2.0 * torch.atan2(torch.linalg.vector_norm(q[..., 1:], dim=-1), q[..., 0].abs())


# ---------------------------------------------------------------------------------------------------- Euler angles
def euler_xyz_to_matrix(angles: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``R = Rz(c) @ Ry(b) @ Rx(a)`` (rotate about fixed x, then y, then z: scipy's
    ``Rotation.from_euler("xyz", ...)``).

    Args:
        angles: (..., 3) radians (a, b, c).

    Returns:
        (..., 3, 3).
    """
    if angles.shape[-1] != 3:
        raise ValueError(f"angles must have shape (..., 3), got {tuple(angles.shape)}")
    c, s = torch.cos(angles), torch.sin(angles)
    one, zero = torch.ones_like(c[..., 0]), torch.zeros_like(c[..., 0])

    def mat(rows):
        return torch.stack([torch.stack(r, dim=-1) for r in rows], dim=-2)

    rx = mat([(one, zero, zero), (zero, c[..., 0], -s[..., 0]), (zero, s[..., 0], c[..., 0])])
    ry = mat([(c[..., 1], zero, s[..., 1]), (zero, one, zero), (-s[..., 1], zero, c[..., 1])])
    rz = mat([(c[..., 2], -s[..., 2], zero), (s[..., 2], c[..., 2], zero), (zero, zero, one)])
    return rz @ ry @ rx
