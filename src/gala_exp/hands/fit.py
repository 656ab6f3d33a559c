"""Lift 21 hand keypoints to a hand mesh: fit the project's articulated hand (`embodiments.procedural_hand`) to them.

Routes that give keypoints but no mesh — EgoDex's ARKit hand joints, a keypoint detector (mediapipe's 21
landmarks) — need a surface for the hand sidecar, whose clouds are sampled from a mesh (App. A-a). Per frame and
hand, this solves

    min_{q, R, p, s}  Σ_i w_i |p + s R k_i(q) - x_i|² / Σ_i w_i  +  λ mean(q²)   (k_i: the hand's keypoints at the
                                                                            origin; the first term in mm², λ 1e-3)

over the 20 joint angles q (kept inside the joint limits by a steep penalty, then clipped), the wrist rotation R, position p and one
scale s per call (a person's hand size), with L-BFGS from the orientation of the palm frames (eq. 16) of the target
and of the rest hand; then the posed mesh and keypoints are the fitted hand's (so the sidecar's keypoints and mesh
agree, as a reconstructor's do). The residual per frame is returned: a frame the hand model cannot explain shows.

*Reading*: the procedural hand stands in for MANO (whose files are licensed). Fitting it to keypoints that the same
model produced (the mini corpus) flatters the fit; real keypoints leave a residual of a few millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from gala_exp.embodiments.procedural_hand import ProceduralHand
from gala_exp.geometry.hand import palm_frame
from gala_exp.hands.mano import rodrigues

__all__ = ["HandFit", "fit_hand"]


@dataclass
class HandFit:
    """The fitted hands of T frames (one side). Rows where `valid` is False (no usable target) are zeros."""

    q: np.ndarray  # (T, 20) joint angles, radians
    rotation: np.ndarray  # (T, 3, 3) wrist rotation
    position: np.ndarray  # (T, 3) wrist position
    scale: float  # hand size relative to the model's
    keypoints: np.ndarray  # (T, 21, 3) the fitted hand's keypoints
    vertices: np.ndarray  # (T, V, 3) float32, the fitted hand's mesh
    faces: np.ndarray  # (F, 3)
    residual: np.ndarray  # (T,) RMS keypoint error, the targets' unit
    valid: np.ndarray  # (T,) bool


def _model_keypoints(hand: ProceduralHand, q, rot):
    """Keypoints of the hand at the origin with wrist rotation `rot`, unit scale: (T, 21, 3)."""
    return hand.keypoints(q, (torch.zeros(q.shape[0], 3, dtype=q.dtype), rot))


def fit_hand(target, side: str, *, weights=None, hand: ProceduralHand | None = None, fit_scale: bool = True,
             prior: float = 1e-3, max_iter: int = 200) -> HandFit:
    """Fit the hand to `target` keypoints (T, 21, 3) OpenPose order, metres (frames with a non-finite keypoint or
    a degenerate palm are skipped); `weights` (T, 21) per keypoint confidences (default 1)."""
    hand = hand or ProceduralHand(side)
    x = torch.as_tensor(np.asarray(target, dtype=np.float64))
    if x.ndim != 3 or x.shape[1:] != (21, 3):
        raise ValueError(f"target keypoints must be (T, 21, 3), got {tuple(x.shape)}")
    t = x.shape[0]
    w = torch.ones(t, 21, dtype=torch.float64) if weights is None \
        else torch.as_tensor(np.asarray(weights, dtype=np.float64)).reshape(t, 21)
    r_t, origin, ok = palm_frame(x)
    ok = ok & torch.isfinite(w).all(1) & (w.sum(1) > 0)
    v = torch.zeros(t, hand.num_vertices, 3, dtype=torch.float32)
    out = HandFit(np.zeros((t, hand.num_joints)), np.tile(np.eye(3), (t, 1, 1)), np.zeros((t, 3)), 1.0,
                  np.zeros((t, 21, 3)), v.numpy(), hand.faces.copy(), np.full(t, np.nan), ok.numpy())
    if not ok.any():
        return out
    idx = torch.nonzero(ok)[:, 0]
    x, w, r_t, origin = x[idx], w[idx], r_t[idx], origin[idx]
    n = len(idx)
    rest = torch.as_tensor(hand.keypoints(hand.rest_pose()))
    r_0, _, _ = palm_frame(rest)
    r_init = r_t @ r_0.T  # the rest hand's palm frame onto the target's
    size = lambda k: (k[..., [5, 9, 13, 17], :] - k[..., :1, :]).norm(dim=-1).mean(-1)  # noqa: E731
    s_init = float((size(x) / size(rest)).median()) if fit_scale else 1.0

    lo, hi = (torch.as_tensor(hand.joint_limits[:, i]) for i in (0, 1))
    u = torch.clamp(torch.zeros(n, hand.num_joints, dtype=torch.float64), lo, hi).requires_grad_(True)
    dr = torch.zeros(n, 3, dtype=torch.float64, requires_grad=True)
    dp = torch.zeros(n, 3, dtype=torch.float64, requires_grad=True)
    log_s = torch.tensor(np.log(s_init), dtype=torch.float64, requires_grad=fit_scale)

    p_init = origin - s_init * (r_init @ rest[0])  # the model's wrist keypoint is not its frame's origin

    def pose():
        q = u
        rot = rodrigues(dr) @ r_init
        pos = p_init + dp
        return q, rot, pos, torch.exp(log_s)

    def residuals():
        q, rot, pos, s = pose()
        k = pos[:, None] + s * _model_keypoints(hand, q, rot)
        return k, q

    wsum = w.sum()
    unit = 1000.0  # the data term in mm² (conditioning; `prior` is per rad² against it)
    # two stages: the joint angles and the wrist's rotation with its position and the scale held at their
    # estimates (the wrist keypoint and the palm's size are observed), then everything; fitting all at once lets
    # the translation and scale absorb the fingers' curl and stop in a poor minimum
    for params in ([u, dr], [u, dr, dp] + ([log_s] if fit_scale else [])):
        opt = torch.optim.LBFGS(params, lr=1.0, max_iter=max_iter, line_search_fn="strong_wolfe",
                                tolerance_grad=1e-10, tolerance_change=1e-12, history_size=20)

        def closure():
            opt.zero_grad()
            k, q = residuals()
            outside = torch.relu(lo - q) + torch.relu(q - hi)  # the joint limits, as a steep penalty
            loss = (w * (((k - x) * unit) ** 2).sum(-1)).sum() / wsum + prior * (q**2).mean() \
                + 1e4 * (outside**2).sum() / n
            loss.backward()
            return loss

        opt.step(closure)
    with torch.no_grad():
        u.copy_(hand.clip(u))  # exactly inside the limits
        q, rot, pos, s = pose()
        k = pos[:, None] + s * _model_keypoints(hand, q, rot)
        verts, _ = hand.mesh(q, (torch.zeros(n, 3, dtype=torch.float64), rot))
        verts = pos[:, None].float() + float(s) * verts
        resid = (((k - x) ** 2).sum(-1) * w).sum(1).div(w.sum(1)).sqrt()
    ii = idx.numpy()
    out.q[ii], out.rotation[ii], out.position[ii] = q.detach().numpy(), rot.numpy(), pos.numpy()
    out.scale = float(s)
    out.keypoints[ii] = k.numpy()
    out.vertices[ii] = verts.numpy()
    out.residual[ii] = resid.numpy()
    return out
