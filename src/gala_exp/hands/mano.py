"""MANO (Romero et al. 2017): the hand model every reconstructor of App. A-a outputs, as a batched torch layer.

A MANO model file (``MANO_RIGHT.pkl`` / ``MANO_LEFT.pkl``) is licensed: it is never downloaded here, a user points
``ManoModel.load`` at their own copy. The layer is the model's published linear-blend skinning, written from the
paper's equations (no code of manopth or smplx is used)::

    v_shaped = T + S β                                   T: v_template (V, 3), S: shapedirs (V, 3, 10)
    J        = 𝒥 v_shaped                                𝒥: J_regressor (16, V)
    R_k      = exp(θ_k)  (Rodrigues), k = 0..15          θ = [global orient (3) | hand pose (45)]
    v_posed  = v_shaped + P vec(R_1..15 - I)             P: posedirs (V, 3, 135)
    G_0 = [R_0 | J_0],  G_k = G_parent(k) [R_k | J_k - J_parent(k)]
    v        = Σ_k w_vk (G_k - [0 | G_k^R J_k]) [v_posed; 1] + t      w: weights (V, 16), t: translation

The hand pose is either 45 axis-angle values (three per finger joint) or ``ncomps`` PCA coefficients over the
file's ``hands_components``; in both, the file's ``hands_mean`` is added unless ``flat_hand_mean`` (manopth's flag;
HOI4D and the HaMeR family use ``flat_hand_mean=True`` with full axis-angle poses — check your release's own code).
Outputs are in the model file's unit (MANO's are metres) and the caller's frame.

``keypoints21`` gives the 21 keypoints in OpenPose order: the 16 posed joints plus five fingertip vertices
(``MANO_TIP_VERTEX_IDS``), reordered with ``geometry.hand.mano_to_openpose`` — what the hand sidecar stores.

File format: a pickle (protocol 2, latin-1 strings) of a dict with at least ``v_template``, ``shapedirs``,
``posedirs``, ``J_regressor`` (a dense array or a scipy sparse matrix), ``weights``, ``kintree_table`` and ``f``,
plus ``hands_components`` / ``hands_mean`` for PCA poses. The files MANO distributes store some arrays as chumpy
objects: they load when the ``chumpy`` package is importable, and otherwise fail with a message saying how to
convert them to plain numpy once.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gala_exp.geometry.hand import MANO_TIP_VERTEX_IDS, mano_to_openpose

__all__ = ["MANO_NUM_FACES", "MANO_NUM_JOINTS", "MANO_NUM_VERTICES", "MANO_PARENTS", "ManoModel", "rodrigues"]

MANO_NUM_VERTICES = 778
MANO_NUM_FACES = 1538
MANO_NUM_JOINTS = 16
#: the kinematic tree of MANO's 16 joints (wrist; index, middle, pinky, ring, thumb, three each, base first)
MANO_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14)
_REQUIRED = ("v_template", "shapedirs", "posedirs", "J_regressor", "weights", "kintree_table", "f")


def rodrigues(rotvec: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> rotation matrices (..., 3, 3); exact at and near zero angle (Taylor terms there)."""
    theta2 = (rotvec * rotvec).sum(-1, keepdim=True)
    small = theta2 < 1e-12
    theta = torch.sqrt(torch.where(small, torch.ones_like(theta2), theta2))
    # sin(θ)/θ and (1 - cos θ)/θ², with their series where θ is tiny (no 0/0 in values or gradients)
    a = torch.where(small, 1 - theta2 / 6, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24, (1 - torch.cos(theta)) / torch.where(small, torch.ones_like(theta2),
                                                                                      theta2))
    x, y, z = rotvec.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*rotvec.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device).expand_as(k)
    return eye + a[..., None] * k + b[..., None] * (k @ k)


class _Unpickler(pickle.Unpickler):
    def find_class(self, module, name):
        if module.split(".")[0] == "chumpy":
            try:
                return super().find_class(module, name)
            except ImportError as e:
                raise ValueError(
                    "this MANO file stores arrays as chumpy objects and chumpy is not installed: install chumpy, or "
                    "convert the file once to plain numpy arrays (load it where chumpy is importable, replace each "
                    "value with np.asarray(value) and pickle the dict again)") from e
        return super().find_class(module, name)


def _dense(x, key: str, path) -> np.ndarray:
    if hasattr(x, "toarray"):  # scipy sparse (J_regressor in MANO's files)
        x = x.toarray()
    elif hasattr(x, "r") and not isinstance(x, np.ndarray):  # a chumpy object: its value
        x = x.r
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: MANO field {key!r} is not numeric ({type(x).__name__})") from e


@dataclass(frozen=True)
class _Arrays:
    v_template: np.ndarray
    shapedirs: np.ndarray
    posedirs: np.ndarray
    J_regressor: np.ndarray
    weights: np.ndarray
    parents: tuple[int, ...]
    faces: np.ndarray
    hands_components: np.ndarray | None
    hands_mean: np.ndarray | None


class ManoModel(torch.nn.Module):
    """One side's MANO model as a batched layer (see the module docstring).

        mano = ManoModel.load("~/mano/MANO_RIGHT.pkl", side="right")
        out = mano(global_orient (B, 3), hand_pose (B, 45), betas (B, 10), transl (B, 3))
        out["vertices"] (B, 778, 3), out["joints"] (B, 16, 3), out["keypoints"] (B, 21, 3) OpenPose order
    """

    def __init__(self, arrays: _Arrays, *, side: str, flat_hand_mean: bool = True, source: str | None = None):
        super().__init__()
        if side not in ("left", "right"):
            raise ValueError(f"side must be 'left' or 'right', got {side!r}")
        self.side, self.flat_hand_mean, self.source = side, bool(flat_hand_mean), source
        self.parents = arrays.parents
        f64 = torch.float64
        self.register_buffer("v_template", torch.as_tensor(arrays.v_template, dtype=f64))
        self.register_buffer("shapedirs", torch.as_tensor(arrays.shapedirs, dtype=f64))
        self.register_buffer("posedirs", torch.as_tensor(arrays.posedirs, dtype=f64).reshape(-1, 3, 135))
        self.register_buffer("J_regressor", torch.as_tensor(arrays.J_regressor, dtype=f64))
        self.register_buffer("weights", torch.as_tensor(arrays.weights, dtype=f64))
        self.register_buffer("faces", torch.as_tensor(arrays.faces, dtype=torch.int64))
        comps = arrays.hands_components
        mean = arrays.hands_mean
        self.register_buffer("hands_components", None if comps is None else torch.as_tensor(comps, dtype=f64))
        self.register_buffer("hands_mean", torch.zeros(45, dtype=f64) if mean is None
                             else torch.as_tensor(mean, dtype=f64).reshape(45))

    # ------------------------------------------------------------------------------------------------ loading
    @classmethod
    def load(cls, path: str | os.PathLike, *, side: str | None = None, flat_hand_mean: bool = True) -> ManoModel:
        """Read a MANO model file (the user's licensed copy; see the module docstring for the format). `side`
        defaults to the file name's (``MANO_LEFT`` / ``MANO_RIGHT``)."""
        path = Path(path).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"MANO model file not found: {path} (MANO is licensed: download MANO_RIGHT.pkl "
                                    "and MANO_LEFT.pkl from mano.is.tue.mpg.de yourself and point at them)")
        if side is None:
            name = path.name.lower()
            side = "left" if "left" in name else "right" if "right" in name else None
            if side is None:
                raise ValueError(f"{path}: cannot tell the hand's side from the file name; pass side='left'|'right'")
        with open(path, "rb") as fh:
            try:
                raw = _Unpickler(fh, encoding="latin1").load()
            except ValueError:
                raise
            except Exception as e:
                raise ValueError(f"{path}: not a readable MANO pickle ({type(e).__name__}: {e})") from e
        if not isinstance(raw, dict):
            raise ValueError(f"{path}: a MANO file holds a dict, got {type(raw).__name__}")
        missing = [k for k in _REQUIRED if k not in raw]
        if missing:
            raise ValueError(f"{path}: MANO fields missing: {missing}")
        d = {k: _dense(raw[k], k, path) for k in _REQUIRED}
        for k in ("hands_components", "hands_mean"):
            d[k] = _dense(raw[k], k, path) if raw.get(k) is not None else None
        return cls(_check(d, path), side=side, flat_hand_mean=flat_hand_mean, source=str(path))

    # ------------------------------------------------------------------------------------------------ forward
    @property
    def num_vertices(self) -> int:
        return int(self.v_template.shape[0])

    def full_pose(self, hand_pose: torch.Tensor, *, pca: bool = False) -> torch.Tensor:
        """The 45 axis-angle values of the 15 finger joints, from axis-angle or PCA coefficients (B, ncomps)."""
        if pca:
            if self.hands_components is None:
                raise ValueError(f"{self.source}: this MANO file has no hands_components: PCA poses need them")
            n = hand_pose.shape[-1]
            if not 1 <= n <= self.hands_components.shape[0]:
                raise ValueError(f"PCA hand pose: 1..{self.hands_components.shape[0]} coefficients, got {n}")
            pose = hand_pose @ self.hands_components[:n].to(hand_pose.dtype)
        else:
            if hand_pose.shape[-1] != 45:
                raise ValueError(f"axis-angle hand pose: 45 values (15 joints x 3), got {hand_pose.shape[-1]}")
            pose = hand_pose
        return pose if self.flat_hand_mean else pose + self.hands_mean.to(pose.dtype)

    def forward(self, global_orient, hand_pose, betas=None, transl=None, *, pca: bool = False) -> dict:
        """Pose the hand. global_orient (B, 3) axis-angle of the wrist; hand_pose (B, 45) axis-angle (or (B, n)
        PCA coefficients with ``pca=True``); betas (B, <=10) shape; transl (B, 3). Float64 inside; the outputs take
        the dtype of ``global_orient``."""
        dtype = global_orient.dtype
        go = torch.as_tensor(global_orient, dtype=torch.float64)
        if go.ndim != 2 or go.shape[1] != 3:
            raise ValueError(f"global_orient must be (B, 3), got {tuple(go.shape)}")
        b = go.shape[0]
        pose = self.full_pose(torch.as_tensor(hand_pose, dtype=torch.float64).reshape(b, -1), pca=pca)
        n_shape = self.shapedirs.shape[-1]
        beta = torch.zeros(b, n_shape, dtype=torch.float64) if betas is None \
            else torch.as_tensor(betas, dtype=torch.float64).reshape(b, -1)
        if beta.shape[1] > n_shape:
            raise ValueError(f"betas: at most {n_shape} shape coefficients, got {beta.shape[1]}")
        beta = torch.nn.functional.pad(beta, (0, n_shape - beta.shape[1]))
        t = torch.zeros(b, 3, dtype=torch.float64) if transl is None \
            else torch.as_tensor(transl, dtype=torch.float64).reshape(b, 3)
        for name, x in (("global_orient", go), ("hand_pose", pose), ("betas", beta), ("transl", t)):
            if not torch.isfinite(x).all():
                raise ValueError(f"MANO {name} holds non-finite values")

        v_shaped = self.v_template + torch.einsum("vcs,bs->bvc", self.shapedirs, beta)  # (B, V, 3)
        joints = torch.einsum("jv,bvc->bjc", self.J_regressor, v_shaped)  # (B, 16, 3)
        rot = rodrigues(torch.cat([go, pose], dim=1).reshape(b, MANO_NUM_JOINTS, 3))  # (B, 16, 3, 3)
        eye = torch.eye(3, dtype=torch.float64)
        pose_feature = (rot[:, 1:] - eye).reshape(b, 135)
        v_posed = v_shaped + torch.einsum("vcp,bp->bvc", self.posedirs, pose_feature)

        g_rot, g_t = [rot[:, 0]], [joints[:, 0]]
        for k in range(1, MANO_NUM_JOINTS):
            p = self.parents[k]
            g_rot.append(g_rot[p] @ rot[:, k])
            g_t.append((g_rot[p] @ (joints[:, k] - joints[:, p])[..., None])[..., 0] + g_t[p])
        g_rot = torch.stack(g_rot, dim=1)  # (B, 16, 3, 3)
        g_t = torch.stack(g_t, dim=1)  # (B, 16, 3): the posed joints
        a_t = g_t - (g_rot @ joints[..., None])[..., 0]  # the skinning transforms' translations
        w_rot = torch.einsum("vk,bkij->bvij", self.weights, g_rot)
        w_t = torch.einsum("vk,bki->bvi", self.weights, a_t)
        verts = (w_rot @ v_posed[..., None])[..., 0] + w_t + t[:, None]
        posed_joints = g_t + t[:, None]
        tips = verts[:, list(MANO_TIP_VERTEX_IDS)]
        keypoints = mano_to_openpose(torch.cat([posed_joints, tips], dim=1))
        return {"vertices": verts.to(dtype), "joints": posed_joints.to(dtype), "keypoints": keypoints.to(dtype)}


def _check(d: dict, path) -> _Arrays:
    v = d["v_template"]
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"{path}: v_template must be (V, 3), got {v.shape}")
    n = v.shape[0]
    if n <= max(MANO_TIP_VERTEX_IDS):
        raise ValueError(f"{path}: {n} template vertices; MANO's fingertip vertices need {max(MANO_TIP_VERTEX_IDS) + 1}")
    shapes = {"shapedirs": (n, 3), "posedirs": (n, 3), "J_regressor": (MANO_NUM_JOINTS, n),
              "weights": (n, MANO_NUM_JOINTS)}
    for k, want in shapes.items():
        if d[k].shape[:2] != want:
            raise ValueError(f"{path}: {k} must start with shape {want}, got {d[k].shape}")
    if d["posedirs"].shape[2:] != (135,):
        raise ValueError(f"{path}: posedirs must be (V, 3, 135) (15 joints x 9), got {d['posedirs'].shape}")
    if d["shapedirs"].ndim != 3:
        raise ValueError(f"{path}: shapedirs must be (V, 3, n_betas), got {d['shapedirs'].shape}")
    kt = d["kintree_table"]
    if kt.shape != (2, MANO_NUM_JOINTS):
        raise ValueError(f"{path}: kintree_table must be (2, 16), got {kt.shape}")
    parents = tuple(-1 if i == 0 else int(p) for i, p in enumerate(kt[0]))
    if parents != MANO_PARENTS:
        raise ValueError(f"{path}: kintree_table's parents {parents} are not MANO's {MANO_PARENTS}")
    f = d["f"]
    if f.ndim != 2 or f.shape[1] != 3 or f.min() < 0 or f.max() >= n or not np.all(f == np.round(f)):
        raise ValueError(f"{path}: f must be (F, 3) vertex indices below {n}")
    comps = d["hands_components"]
    if comps is not None and (comps.ndim != 2 or comps.shape[1] != 45):
        raise ValueError(f"{path}: hands_components must be (ncomps, 45), got {comps.shape}")
    mean = d["hands_mean"]
    if mean is not None and mean.size != 45:
        raise ValueError(f"{path}: hands_mean must hold 45 values, got {mean.size}")
    if not np.allclose(d["weights"].sum(1), 1.0, atol=1e-4):
        raise ValueError(f"{path}: skinning weights must sum to 1 per vertex")
    return _Arrays(v, d["shapedirs"], d["posedirs"], d["J_regressor"], d["weights"], parents,
                   f.astype(np.int64), comps, mean)
