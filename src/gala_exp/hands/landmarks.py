"""Hands from video without WiLoR: MediaPipe's 21 landmarks per hand, lifted to the camera frame and fitted with the
project's hand model — the embedded default of App. A-a's reconstruction (a *reading*: WiLoR's weights and MANO's
files cannot be had here; the reconstructor interface is the same, :class:`HandEstimator`).

::

    frames (T, H, W, 3) uint8 ──MediaPipeHands──► Landmarks: per frame and hand (0 left, 1 right) 21 image
        landmarks (pixels + relative depth) and 21 metric ones (metres, hand-centred), detected, score
      ──lift_to_camera (K)──► (T, 2, 21, 3) camera-frame keypoints: the metric hand translated so that it projects
        onto the image landmarks (linear least squares in the translation)
      ──hands.fit.fit_hand──► the fitted hand's mesh and keypoints: the hand sidecar's (T, 2, V, 3), (T, 2, 21, 3)

MediaPipe runs in its own environment (``mediapipe==0.10.14`` pins protobuf < 5, which the project's packages do
not accept; its wheel ships the palm-detection and hand-landmark models, so nothing is downloaded): `scripts/env.sh`
makes it as ``.venv-hands`` beside ``.venv``; ``GALA_HANDS_PYTHON`` names another interpreter. The landmarker
itself is `_mediapipe_worker.py`, called once per stack of frames with files in a temporary directory.
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

__all__ = ["HANDS_PYTHON_ENV", "ROUTES", "HandEstimator", "HandReconstructor", "LandmarkReconstructor", "Landmarks",
           "MediaPipeHands", "fit_landmarks", "hands_python", "lift_to_camera", "reconstruct"]

#: the environment variable naming the interpreter that has mediapipe (default: <repo>/.venv-hands/bin/python)
HANDS_PYTHON_ENV = "GALA_HANDS_PYTHON"
WORKER = Path(__file__).with_name("_mediapipe_worker.py")


@dataclass
class Landmarks:
    """A landmarker's output for T frames; hand slot 0 is the left hand, 1 the right (the person's own)."""

    image: np.ndarray  # (T, 2, 21, 3) x, y pixels (u right, v down) and the landmarker's relative depth
    world: np.ndarray  # (T, 2, 21, 3) metres, hand-centred, camera-aligned axes (x right, y down, z away)
    score: np.ndarray  # (T, 2) handedness confidence, 0 where no hand
    detected: np.ndarray  # (T, 2) bool

    def __post_init__(self) -> None:
        T = len(self.detected)
        for name, shape in (("image", (T, 2, 21, 3)), ("world", (T, 2, 21, 3)), ("score", (T, 2)),
                            ("detected", (T, 2))):
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Landmarks.{name} must be {shape}, got {np.shape(getattr(self, name))}")


class HandEstimator(Protocol):
    """What a reconstructor from video offers: (T, H, W, 3) uint8 RGB frames -> :class:`Landmarks`."""

    def __call__(self, frames: np.ndarray) -> Landmarks: ...


class HandReconstructor(Protocol):
    """What both routes from video offer (this module's landmarks + fit; :mod:`gala_exp.hands.mesh_regressor`'s
    WiLoR / HaMeR-style meshes): (T, H, W, 3) uint8 RGB frames and their (3, 3) intrinsics -> the hand sidecar's
    arrays: ``vertices`` (T, 2, V, 3) and ``keypoints`` (T, 2, 21, 3) in the camera frame (metres), ``valid``
    (T, 2), ``faces`` (F, 3); slot 0 the left hand. ``topology`` names the mesh (the sidecar's), ``faces()`` gives
    it without running anything."""

    topology: str

    def faces(self) -> np.ndarray: ...

    def __call__(self, frames: np.ndarray, K: np.ndarray) -> dict: ...


def hands_python() -> Path:
    """The interpreter that runs the landmarker (``$GALA_HANDS_PYTHON``, else ``<repo>/.venv-hands/bin/python``)."""
    env = os.environ.get(HANDS_PYTHON_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / ".venv-hands" / "bin" / "python"


class MediaPipeHands:
    """MediaPipe's hand landmarker (``mp.solutions.hands``, the full model) in its own environment.

    Args:
        python: its interpreter (default :func:`hands_python`).
        min_detection_confidence: the palm detector's threshold (MediaPipe's default 0.5; 0.3 here, a *reading*).
        model_complexity: 1 (the full landmark model) or 0 (lite).
        video: track hands across frames (MediaPipe's video mode) instead of detecting in every frame.
        timeout_s: a stack of frames that takes longer is an error (the worker is killed).
    """

    def __init__(self, python: str | Path | None = None, *, min_detection_confidence: float = 0.3,
                 model_complexity: int = 1, video: bool = False, timeout_s: float = 3600.0) -> None:
        self.python = Path(python) if python is not None else hands_python()
        if not 0 < min_detection_confidence < 1:
            raise ValueError(f"min_detection_confidence must be in (0, 1), got {min_detection_confidence}")
        if model_complexity not in (0, 1):
            raise ValueError(f"model_complexity must be 0 or 1, got {model_complexity}")
        self.min_detection_confidence = float(min_detection_confidence)
        self.model_complexity = int(model_complexity)
        self.video = bool(video)
        self.timeout_s = float(timeout_s)

    def available(self) -> bool:
        return self.python.is_file()

    def __call__(self, frames: np.ndarray) -> Landmarks:
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
            raise ValueError(f"frames must be (T, H, W, 3) uint8 RGB, got {frames.dtype} {frames.shape}")
        if not self.available():
            raise FileNotFoundError(
                f"no interpreter with mediapipe at {self.python}: run `bash scripts/env.sh` (it makes .venv-hands "
                f"with mediapipe==0.10.14) or set {HANDS_PYTHON_ENV}=/path/to/python")
        with tempfile.TemporaryDirectory(prefix="gala_hands_") as tmp:
            src, out = Path(tmp) / "frames.npy", Path(tmp) / "landmarks.npz"
            np.save(src, np.ascontiguousarray(frames))
            cmd = [str(self.python), str(WORKER), str(src), str(out), "--min-detection",
                   str(self.min_detection_confidence), "--complexity", str(self.model_complexity)]
            if self.video:
                cmd.append("--video")
            env = {**os.environ, "GLOG_minloglevel": "2", "TF_CPP_MIN_LOG_LEVEL": "2"}
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=self.timeout_s, env=env)
            if proc.returncode != 0 or not out.is_file():
                tail = "\n".join(proc.stderr.strip().splitlines()[-8:])
                raise RuntimeError(f"the hand landmarker failed (exit {proc.returncode}) on {len(frames)} "
                                   f"frames:\n{tail}")
            with np.load(out) as z:
                return Landmarks(z["image"], z["world"], z["score"], z["detected"].astype(bool))


def lift_to_camera(world: np.ndarray, image_uv: np.ndarray, K: np.ndarray, *, min_depth: float = 1e-3
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Translate metric hand landmarks into the camera frame: the t minimising the image-plane residual of
    ``project(K, X_i + t)`` against the image landmarks, in its linearised form (each point gives
    ``fx (X + tx) - (u - cx)(Z + tz) = 0`` and the same in y: 2 x 21 equations, 3 unknowns) — exact when the
    landmarks are a projection of a translated metric hand.

    ``world`` (..., 21, 3) metres, ``image_uv`` (..., 21, 2) pixels, ``K`` (3, 3). Returns the (..., 21, 3)
    camera-frame keypoints and a (...) validity mask (a finite solution with every keypoint ``min_depth`` in front
    of the camera)."""
    X = np.asarray(world, dtype=np.float64)
    uv = np.asarray(image_uv, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    if X.shape[-2:] != (21, 3) or uv.shape[-2:] != (21, 2) or X.shape[:-1] != uv.shape[:-1] or K.shape != (3, 3):
        raise ValueError(f"lift_to_camera: world (..., 21, 3), image_uv (..., 21, 2) and K (3, 3), got "
                         f"{X.shape}, {uv.shape}, {K.shape}")
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    du, dv = uv[..., 0] - cx, uv[..., 1] - cy
    zeros, ones = np.zeros_like(du), np.ones_like(du)
    # rows: [fx, 0, -du] t = du Z - fx X ; [0, fy, -dv] t = dv Z - fy Y
    A = np.concatenate([np.stack([fx * ones, zeros, -du], -1), np.stack([zeros, fy * ones, -dv], -1)], -2)
    b = np.concatenate([du * X[..., 2] - fx * X[..., 0], dv * X[..., 2] - fy * X[..., 1]], -1)
    ata = np.einsum("...ij,...ik->...jk", A, A)
    atb = np.einsum("...ij,...i->...j", A, b)
    with np.errstate(all="ignore"):
        det = np.linalg.det(ata)
        good = np.isfinite(det) & (np.abs(det) > 1e-12)
        t = np.where(good[..., None], np.linalg.solve(np.where(good[..., None, None], ata, np.eye(3)), atb), np.nan)
    out = X + t[..., None, :]
    valid = good & np.isfinite(out).all((-1, -2)) & (out[..., 2] > min_depth).all(-1)
    return out, valid


#: how landmarks become a fitted hand (:func:`fit_landmarks`)
ROUTES = ("lift", "reproject")


def fit_landmarks(lm: Landmarks, K: np.ndarray, *, route: str = "lift", scale: float = 1.0) -> dict:
    """Landmarks of T frames -> the hand sidecar's arrays: ``keypoints`` (T, 2, 21, 3) camera frame, metres,
    ``vertices`` (T, 2, V, 3), ``faces``, the fit's ``residual`` (T, 2) and ``valid`` (T, 2) — the fitted hand's
    keypoints, so mesh and keypoints agree; zeros where not valid — plus the ``lifted`` keypoints before the fit.

    ``route``: ``"lift"`` fits the hand model to the lifted 3D points (its size read off their palm);
    ``"reproject"`` fits it to the image landmarks by reprojection at size ``scale`` (relative to the model's),
    started from the 3D fit (``fit_hand(camera=...)``)."""
    from gala_exp.batch import SIDES
    from gala_exp.hands.fit import fit_hand

    if route not in ROUTES:
        raise ValueError(f"fit_landmarks: route must be one of {ROUTES}, got {route!r}")
    lifted, ok = lift_to_camera(lm.world, lm.image[..., :2], K)
    valid = lm.detected & ok
    T = len(valid)
    keypoints = np.zeros((T, 2, 21, 3))
    residual = np.full((T, 2), np.nan)
    vertices = faces = None
    for h, side in enumerate(SIDES):
        found = valid[:, h, None, None]
        target = np.where(found, lifted[:, h], np.nan)
        res = fit_hand(target, side) if route == "lift" else \
            fit_hand(target, side, camera=K, image_uv=np.where(found, lm.image[:, h, :, :2], np.nan), scale=scale)
        if vertices is None:  # the fitted hand's topology
            vertices = np.zeros((T, 2, res.vertices.shape[1], 3), np.float32)
            faces = res.faces
        keep = res.valid & valid[:, h]
        vertices[keep, h] = res.vertices[keep]
        keypoints[keep, h] = res.keypoints[keep]
        residual[keep, h] = res.residual[keep]
        valid[:, h] = keep
    return {"keypoints": keypoints, "vertices": vertices, "faces": faces, "residual": residual, "valid": valid,
            "lifted": np.where((lm.detected & ok)[..., None, None], lifted, 0.0)}


def reconstruct(frames: np.ndarray, K: np.ndarray, estimator: HandEstimator, *, route: str = "lift") -> dict:
    """Frames of one episode -> :func:`fit_landmarks`'s arrays (the hand sidecar's) and the raw ``landmarks``."""
    lm = estimator(frames)
    return {"landmarks": lm, **fit_landmarks(lm, K, route=route)}


class LandmarkReconstructor:
    """The landmark route as a :class:`HandReconstructor`: ``estimator`` (default :class:`MediaPipeHands`) then
    :func:`fit_landmarks` with ``route`` — the project's procedural hand fitted to each detected hand."""

    topology = "procedural_hand"

    def __init__(self, estimator: HandEstimator | None = None, *, route: str = "lift") -> None:
        if route not in ROUTES:
            raise ValueError(f"LandmarkReconstructor: route must be one of {ROUTES}, got {route!r}")
        self.estimator = estimator if estimator is not None else MediaPipeHands()
        self.route = route

    def faces(self) -> np.ndarray:
        from gala_exp.embodiments.procedural_hand import ProceduralHand

        return ProceduralHand("right").faces.copy()

    def __call__(self, frames: np.ndarray, K: np.ndarray) -> dict:
        out = reconstruct(frames, K, self.estimator, route=self.route)
        return {k: out[k] for k in ("vertices", "keypoints", "valid", "faces")}
