"""Lift 21 hand keypoints to a hand mesh: fit the project's articulated hand (`embodiments.procedural_hand`) to them.

Routes that give keypoints but no mesh — EgoDex's ARKit hand joints, a keypoint detector (mediapipe's 21
landmarks) — need a surface for the hand sidecar, whose clouds are sampled from a mesh (App. A-a). Per frame and
hand, this solves

    min_{q, R, p}  Σ_i w_i |p + s R k_i(q) - x_i|²        (k_i: the hand's 21 keypoints at the origin)

over the 20 joint angles q (inside the joint limits by projection), the wrist rotation R and position p, with one
hand size s per call read off the palm (the median over frames of the wrist-to-MCP distances against the model's:
the MCPs sit on the palm whatever the pose). Every frame is its own Levenberg-Marquardt problem, solved batched
over frames (Jacobians by central differences), from the rotation that takes the rest hand's palm frame (eq. 16)
onto the target's. The posed mesh and keypoints are then the fitted hand's (so the sidecar's keypoints and mesh
agree, as a reconstructor's do); the RMS residual per frame is returned: a frame the model cannot explain shows.

*Reading*: the procedural hand stands in for MANO (whose files are licensed). Fitting it to keypoints that the same
model produced (the mini corpus) flatters the fit; real keypoints leave a residual of a few millimetres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from gala_exp.embodiments.procedural_hand import ProceduralHand
from gala_exp.geometry.hand import palm_frame
from gala_exp.hands.mano import rodrigues

__all__ = ["HandFit", "fit_hand", "palm_size"]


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


def palm_size(k):
    """Mean wrist-to-MCP distance of (..., 21, 3) keypoints: the palm's size, whatever the fingers do."""
    return (k[..., [5, 9, 13, 17], :] - k[..., :1, :]).norm(dim=-1).mean(-1)


def _model_keypoints(hand: ProceduralHand, q, rot):
    """Keypoints of the hand at the origin with wrist rotation `rot`, unit scale: (T, 21, 3)."""
    return hand.keypoints(q, (torch.zeros(q.shape[0], 3, dtype=q.dtype), rot))


def fit_hand(target, side: str, *, weights=None, hand: ProceduralHand | None = None, fit_scale: bool = True,
             max_iter: int = 15, camera=None, image_uv=None, scale: float | None = None) -> HandFit:
    """Fit the hand to `target` keypoints (T, 21, 3) OpenPose order, metres (frames with a non-finite keypoint or
    a degenerate palm are skipped); `weights` (T, 21) per keypoint confidences (default 1).

    With ``camera`` (3, 3) intrinsics and ``image_uv`` (T, 21, 2) pixels, the fit minimises the *reprojection*
    error of the hand's keypoints instead (a monocular fit: a detector's 2D landmarks are far better than its
    depth); `target` (camera frame) then only starts it (palm rotation, position). From 2D alone size and depth
    trade off, so the hand's size is held: ``scale`` (relative to the model's; default: read off `target`'s palm,
    as without a camera). ``residual`` is then the RMS reprojection error in pixels."""
    hand = hand or ProceduralHand(side)
    x = torch.as_tensor(np.asarray(target, dtype=np.float64))
    if x.ndim != 3 or x.shape[1:] != (21, 3):
        raise ValueError(f"target keypoints must be (T, 21, 3), got {tuple(x.shape)}")
    t = x.shape[0]
    if (camera is None) != (image_uv is None):
        raise ValueError("fit_hand: a reprojection fit needs both camera (3, 3) and image_uv (T, 21, 2)")
    if camera is not None:
        cam = torch.as_tensor(np.asarray(camera, dtype=np.float64))
        uv_all = torch.as_tensor(np.asarray(image_uv, dtype=np.float64))
        if cam.shape != (3, 3) or uv_all.shape != (t, 21, 2):
            raise ValueError(f"fit_hand: camera must be (3, 3) and image_uv ({t}, 21, 2), got {tuple(cam.shape)}, "
                             f"{tuple(uv_all.shape)}")
        x = torch.where(torch.isfinite(uv_all).all(-1, keepdim=True), x, torch.nan)  # no 2D: no target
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
    uv = None if camera is None else uv_all[idx]
    rest = torch.as_tensor(hand.keypoints(hand.rest_pose()))
    r_0, _, _ = palm_frame(rest)
    r_init = r_t @ r_0.T  # the rest hand's palm frame onto the target's
    # one size per call, from the palm (the MCPs sit on it whatever the pose): observed, not iterated
    if scale is not None:
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"fit_hand: scale must be a positive number, got {scale}")
        s_fit = torch.tensor(float(scale), dtype=torch.float64)
    else:
        s_fit = (palm_size(x) / palm_size(rest)).median() if fit_scale else torch.tensor(1.0, dtype=torch.float64)

    lo, hi = (torch.as_tensor(hand.joint_limits[:, i]) for i in (0, 1))
    q = torch.clamp(torch.zeros(n, hand.num_joints, dtype=torch.float64), lo, hi)
    rot = r_init.clone()
    pos = origin - s_fit * (rot @ rest[0])  # the model's wrist keypoint need not be its frame's origin
    if camera is not None:  # start the projection fit from the 3D fit to `target` at the same size
        start = fit_hand(x.numpy(), side, weights=w.numpy(), hand=hand, max_iter=max_iter, scale=float(s_fit))
        q = torch.as_tensor(start.q)
        rot = torch.as_tensor(start.rotation)
        pos = torch.as_tensor(start.position)
    sw = torch.sqrt(w)[..., None]  # (n, 21, 1)

    def model(qq, rr, pp):
        k = _model_keypoints(hand, qq.reshape(-1, hand.num_joints), rr.reshape(-1, 3, 3))
        return pp.reshape(-1, 1, 3) + s_fit * k

    if camera is None:
        R_DIM = 63

        def errors(k):  # (n, M, 21, 3) model keypoints -> (n, M, R) weighted residuals, metres
            return ((k - x[:, None]) * sw[:, None]).reshape(n, k.shape[1], R_DIM)
    else:
        R_DIM = 42
        f_px = cam[0, 0]

        def errors(k):  # the reprojection residual in units of the focal length (pixels / f)
            z = k[..., 2:3].clamp_min(1e-4)  # behind the camera: a large residual, never a division by zero
            proj = (k[..., :2] / z) @ cam[:2, :2].T + cam[:2, 2]
            return ((proj - uv[:, None]) / f_px * sw[:, None]).reshape(n, k.shape[1], R_DIM)

    def residual(qq, rr, pp):  # (n, R) weighted residuals
        return errors(model(qq, rr, pp).reshape(n, 1, 21, 3))[:, 0]

    # Levenberg-Marquardt, every frame its own problem (batched): 26 parameters (20 joints, a rotation increment
    # on the left of the current rotation, the position), the Jacobian by central differences (float64), the
    # joint limits by projection after each step, the damping per frame
    p_dim, h = hand.num_joints + 6, 1e-6
    lam = torch.full((n,), 1e-3, dtype=torch.float64)
    r = residual(q, rot, pos)
    cost = (r * r).sum(1)
    eye = torch.eye(p_dim, dtype=torch.float64)
    for _ in range(max_iter):
        d = torch.cat([eye, -eye]) * h  # (2P, P) perturbations
        qq = q[:, None] + d[None, :, : hand.num_joints]
        rr = rodrigues(d[None, :, hand.num_joints: hand.num_joints + 3].expand(n, -1, -1)) @ rot[:, None]
        pp = pos[:, None] + d[None, :, hand.num_joints + 3:]
        f = errors(model(qq, rr, pp).reshape(n, 2 * p_dim, 21, 3))
        jac = (f[:, :p_dim] - f[:, p_dim:]).transpose(1, 2) / (2 * h)  # (n, R, P)
        jtj = jac.transpose(1, 2) @ jac
        g = (jac.transpose(1, 2) @ r[..., None])[..., 0]
        step = -torch.linalg.solve(jtj + lam[:, None, None] * (eye + torch.diag_embed(jtj.diagonal(dim1=1, dim2=2))),
                                   g)
        q_new = torch.clamp(q + step[:, : hand.num_joints], lo, hi)
        rot_new = rodrigues(step[:, hand.num_joints: hand.num_joints + 3]) @ rot
        pos_new = pos + step[:, hand.num_joints + 3:]
        r_new = residual(q_new, rot_new, pos_new)
        cost_new = (r_new * r_new).sum(1)
        better = cost_new < cost
        q = torch.where(better[:, None], q_new, q)
        rot = torch.where(better[:, None, None], rot_new, rot)
        pos = torch.where(better[:, None], pos_new, pos)
        r = torch.where(better[:, None], r_new, r)
        gain = (cost - cost_new) / cost.clamp_min(1e-30)
        cost = torch.where(better, cost_new, cost)
        lam = torch.where(better, lam * 0.3, lam * 10).clamp(1e-9, 1e9)
        done = (better & (gain < 1e-6)) | (~better & (lam >= 1e6)) | (cost < 1e-14)  # 1e-14 m²: ~0.02 µm RMS
        if bool(done.all()):
            break
    verts, _ = hand.mesh(q, (torch.zeros(n, 3, dtype=torch.float64), rot))
    ii = idx.numpy()
    out.q[ii], out.rotation[ii], out.position[ii] = q.numpy(), rot.numpy(), pos.numpy()
    out.scale = float(s_fit)
    out.keypoints[ii] = model(q, rot, pos).reshape(n, 21, 3).numpy()
    out.vertices[ii] = (pos[:, None].float() + float(s_fit) * verts).numpy()
    rms = (cost / w.sum(1)).sqrt()  # the weighted RMS of the accepted state's residuals (per keypoint)
    out.residual[ii] = (rms if camera is None else rms * f_px).numpy()  # metres, or pixels
    return out
