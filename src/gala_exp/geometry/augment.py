"""Pair-consistent point-cloud augmentation (App. E-a, Table VI).

One similarity transform per (sample, hand), applied identically to the start and the goal cloud, so that the
augmentation changes where a hand is seen from but never the motion between the two frames::

    points (B, 2, H, N, 3)      x' = s R x + t      (about the canonical origin, the wrist/root)
             |  |  |
             |  |  +-- hand (left | right): its own R, s, t
             |  +----- start | goal: shared R, s, t
             +-------- sample

Table VI: rotation within ±5° about each axis, isotropic scale in [0.97, 1.03], translation in [-0.01, 0.01] per
axis of the normalised coordinates (metres x ``point_scale``, docs/design.md §3).
"""

from __future__ import annotations

import math

import torch

from gala_exp.geometry.rotations import euler_xyz_to_matrix

__all__ = ["PairAugment"]


def _finite_number(x, name: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise ValueError(f"PairAugment: {name} must be a finite number, got {x!r}")
    return float(x)


class PairAugment:
    """Random similarity transforms, one per (sample, hand), shared by start and goal (Table VI).

    Args:
        rot_deg: each of the three Euler angles (extrinsic x, y, z) is uniform in [-rot_deg, rot_deg] degrees.
        scale: (lo, hi), isotropic scale uniform in [lo, hi]; 0 < lo <= hi.
        trans: each translation component uniform in [-trans, trans] (normalised units).
    """

    def __init__(self, rot_deg: float = 5.0, scale: tuple[float, float] = (0.97, 1.03), trans: float = 0.01):
        self.rot_deg = _finite_number(rot_deg, "rot_deg")
        if not 0.0 <= self.rot_deg <= 180.0:
            raise ValueError(f"PairAugment: rot_deg must be in [0, 180], got {rot_deg!r}")
        try:
            lo, hi = scale
        except (TypeError, ValueError):
            raise ValueError(f"PairAugment: scale must be a pair (lo, hi), got {scale!r}") from None
        lo, hi = _finite_number(lo, "scale[0]"), _finite_number(hi, "scale[1]")
        if not 0.0 < lo <= hi:
            raise ValueError(f"PairAugment: scale must satisfy 0 < lo <= hi, got {scale!r}")
        self.scale = (lo, hi)
        self.trans = _finite_number(trans, "trans")
        if self.trans < 0.0:
            raise ValueError(f"PairAugment: trans must be >= 0, got {trans!r}")

    def __repr__(self) -> str:
        return f"PairAugment(rot_deg={self.rot_deg}, scale={self.scale}, trans={self.trans})"

    def sample(
        self,
        batch: int,
        hands: int = 2,
        *,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Draw the transforms.

        Returns:
            R: (batch, hands, 3, 3) rotations; s: (batch, hands) scales; t: (batch, hands, 3) translations.
        """
        for name, v in (("batch", batch), ("hands", hands)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"PairAugment.sample: {name} must be a non-negative int, got {v!r}")
        if device is None and generator is not None:
            device = generator.device
        # One float32 draw (every backend has it), so a seed gives the same transforms whatever ``dtype`` is asked
        # for; the matrices are then built in at least float32.
        u = torch.rand(batch, hands, 7, generator=generator, device=device, dtype=torch.float32)
        u = u.to(torch.promote_types(dtype, torch.float32))
        angles = (2.0 * u[..., 0:3] - 1.0) * math.radians(self.rot_deg)
        R = euler_xyz_to_matrix(angles)
        lo, hi = self.scale
        s = lo + (hi - lo) * u[..., 3]
        t = (2.0 * u[..., 4:7] - 1.0) * self.trans
        return R.to(dtype), s.to(dtype), t.to(dtype)

    @staticmethod
    def apply(x: torch.Tensor, R: torch.Tensor, s: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """``x' = s R x + t``, the same transform for every slot along T (start/goal).

        Args:
            x: (B, T, H, ..., 3) points (any number of point dims after H, at least none).
            R: (B, H, 3, 3); s: (B, H); t: (B, H, 3).

        Returns:
            (B, T, H, ..., 3), x's dtype.
        """
        if x.ndim < 4 or x.shape[-1] != 3:
            raise ValueError(f"x must have shape (B, T, H, ..., 3), got {tuple(x.shape)}")
        B, T, H = x.shape[:3]
        if R.shape != (B, H, 3, 3) or s.shape != (B, H) or t.shape != (B, H, 3):
            raise ValueError(f"transforms do not match x {tuple(x.shape)}: R {tuple(R.shape)} (want {(B, H, 3, 3)}), "
                             f"s {tuple(s.shape)} (want {(B, H)}), t {tuple(t.shape)} (want {(B, H, 3)})")
        R, s, t = (v.to(device=x.device, dtype=x.dtype) for v in (R, s, t))
        flat = x.reshape(B, T, H, -1, 3)
        out = torch.einsum("bhij,bthnj->bthni", s[..., None, None] * R, flat) + t[:, None, :, None, :]
        return out.reshape(x.shape)

    def __call__(
        self,
        points: torch.Tensor,
        mask: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Augment a batch of start/goal clouds.

        Args:
            points: (B, 2, H, N, 3) float — (sample, start|goal, hand, point, xyz).
            mask: (B, 2, H) bool validity; masked-out clouds come back exactly zero (not translated by t).
                ``None`` treats every cloud as valid.
            generator: optional ``torch.Generator`` on the points' device.

        Returns:
            (B, 2, H, N, 3), points' dtype and device.
        """
        if points.ndim != 5 or points.shape[1] != 2 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (B, 2, H, N, 3), got {tuple(points.shape)}")
        B, _, H = points.shape[:3]
        R, s, t = self.sample(B, H, device=points.device, dtype=points.dtype, generator=generator)
        out = self.apply(points, R, s, t)
        if mask is not None:
            if mask.shape != points.shape[:3] or mask.dtype != torch.bool:
                raise ValueError(f"mask must be bool of shape {tuple(points.shape[:3])}, got "
                                 f"{mask.dtype} {tuple(mask.shape)}")
            out = torch.where(mask.to(points.device)[..., None, None], out, torch.zeros_like(out))
        return out
