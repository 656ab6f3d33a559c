"""App. A-a's route: a hand detector and a MANO-regressing network (WiLoR; HaMeR and its family share the
interface) -> per frame and hand a MANO mesh (778 vertices) and 21 keypoints in the camera frame — the hand
sidecar's arrays, as :func:`gala_exp.hands.landmarks.reconstruct` gives them for the landmark route.

::

    frame (H, W, 3) uint8 RGB ──detector──► boxes (x0, y0, x1, y1) px, is_right, score; the best box per side
      ──crop──► a square patch around each box (side = rescale x the box's size after widening it to the
        network's aspect), resized to crop_size, mirrored for a left hand (the network knows only right hands),
        normalised by the ImageNet mean / std (``(x / 255 - mean) / std``)
      ──regressor──► per patch MANO's global orient and 15 finger rotations (rotation matrices or axis-angle),
        10 betas, and a weak-perspective camera (s, tx, ty) of the patch: a model point X lands at the patch's
        normalised coordinate s (X + t) in [-1, 1]
      ──MANO (the user's MANO_RIGHT file, never downloaded)──► the right hand in the network's frame, mirrored
        back in x for a left hand (and tx with it)
      ──camera──► the perspective translation that reproduces the weak-perspective patch under K:
        tz = 2 f / (b s), tx' = tx + (cx_box - c_x) tz / f_x, ty' = ty + (cy_box - c_y) tz / f_y
        (b the patch's side in pixels, f = sqrt(f_x f_y): square pixels are assumed)

Conventions that follow WiLoR's and HaMeR's published demos (their code is not used here): the detector sees BGR
(OpenCV's order) and answers class 1 for a right hand; the patch is widened to the 192:256 aspect before its
longest side is taken, padded by ``rescale=2.0``, sized 256; the regressor sees RGB. What the real weights were
never run against here (they cannot be had offline): :class:`WiLoR` builds the real objects from local files —
``wilor`` and ``ultralytics`` installed by the user, their checkpoint, config and detector — and is tested only
through the same code path with a stand-in network (tests/hands/test_mesh_regressor.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

__all__ = ["IMAGENET_MEAN", "IMAGENET_STD", "Detection", "HandDetector", "MeshRegressor", "MeshReconstructor",
           "WiLoR", "crop_patches", "patch_box", "perspective_translation"]

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class Detection:
    """One detected hand: its box (x0, y0, x1, y1) in pixels, which hand, the detector's confidence."""

    box: tuple[float, float, float, float]
    is_right: bool
    score: float


class HandDetector(Protocol):
    """(H, W, 3) uint8 RGB frame -> the hands in it."""

    def __call__(self, frame: np.ndarray) -> Sequence[Detection]: ...


class MeshRegressor(Protocol):
    """(B, 3, S, S) float normalised RGB patches (right hands) -> ``global_orient`` (B, [1,] 3, 3) or (B, 3),
    ``hand_pose`` (B, 15, 3, 3) or (B, 45), ``betas`` (B, 10), ``pred_cam`` (B, 3) = (s, tx, ty)."""

    def __call__(self, patches: torch.Tensor) -> Mapping[str, torch.Tensor]: ...


def patch_box(box: Sequence[float], *, rescale: float = 2.0, aspect: tuple[float, float] = (192.0, 256.0)
              ) -> tuple[float, float, float]:
    """(centre x, centre y, side) of the square patch around a detector box: the box widened (or heightened) to
    the network's width:height ``aspect``, its longer side times ``rescale``."""
    x0, y0, x1, y1 = (float(v) for v in box)
    w, h = x1 - x0, y1 - y0
    if not (w > 0 and h > 0 and all(map(math.isfinite, (x0, y0, x1, y1)))):
        raise ValueError(f"a detection box must be finite with x1 > x0 and y1 > y0, got {tuple(box)}")
    ratio = aspect[0] / aspect[1]
    w, h = (h * ratio, h) if w / h < ratio else (w, w / ratio)
    return (x0 + x1) / 2.0, (y0 + y1) / 2.0, max(w, h) * float(rescale)


def crop_patches(frame: np.ndarray, boxes: Sequence[tuple[float, float, float]], flip: Sequence[bool], *,
                 size: int = 256, mean: Sequence[float] = IMAGENET_MEAN, std: Sequence[float] = IMAGENET_STD
                 ) -> torch.Tensor:
    """(B, 3, size, size) normalised patches of ``frame`` (H, W, 3) uint8 RGB, bilinear, zeros outside the frame:
    patch pixel (i, j) is the frame at (cx + (j + 1/2 - size/2) side / size, cy + (i + 1/2 - size/2) side / size),
    its x mirrored about cx where ``flip``."""
    img = torch.as_tensor(np.ascontiguousarray(frame)).permute(2, 0, 1).float()[None] / 255.0  # (1, 3, H, W)
    H, W = frame.shape[:2]
    grid_1d = (torch.arange(size, dtype=torch.float64) + 0.5 - size / 2.0) / size  # in units of the side
    out = []
    for (cx, cy, side), f in zip(boxes, flip):
        gx = cx + (-grid_1d if f else grid_1d) * side  # pixel coordinates (pixel centres at +0.5)
        gy = cy + grid_1d * side
        # grid_sample's align_corners=False: -1 and 1 are the frame's outer edges
        nx, ny = 2.0 * gx / W - 1.0, 2.0 * gy / H - 1.0
        grid = torch.stack(torch.meshgrid(ny, nx, indexing="ij")[::-1], dim=-1).float()[None]
        out.append(torch.nn.functional.grid_sample(img, grid, mode="bilinear", padding_mode="zeros",
                                                   align_corners=False)[0])
    patches = torch.stack(out) if out else torch.zeros(0, 3, size, size)
    m = torch.as_tensor(mean, dtype=torch.float32).view(1, 3, 1, 1)
    s = torch.as_tensor(std, dtype=torch.float32).view(1, 3, 1, 1)
    return (patches - m) / s


def perspective_translation(cam: np.ndarray, centre: np.ndarray, side: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(B, 3) camera-frame translations from (B, 3) weak-perspective patch cameras (s, tx, ty), the patches'
    (B, 2) centres and (B,) sides in pixels and the intrinsics K (module docstring's formula)."""
    cam, centre, side = np.asarray(cam, float), np.asarray(centre, float), np.asarray(side, float)
    fx, fy, ppx, ppy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    s = cam[:, 0]
    if not np.all(np.isfinite(cam)) or np.any(s <= 0):
        raise ValueError(f"weak-perspective cameras need a finite scale s > 0, got {cam[:, 0]}")
    tz = 2.0 * math.sqrt(fx * fy) / (side * s)
    return np.stack([cam[:, 1] + (centre[:, 0] - ppx) * tz / fx, cam[:, 2] + (centre[:, 1] - ppy) * tz / fy, tz], 1)


def _axis_angle(x: torch.Tensor, joints: int) -> torch.Tensor:
    """(B, joints * 3) axis-angle from (B, [1,] joints, 3, 3) rotation matrices or (B, joints * 3) axis-angle."""
    from gala_exp.geometry.rotations import matrix_to_rotvec

    x = torch.as_tensor(x, dtype=torch.float64)
    b = x.shape[0]
    if x.shape[-2:] == (3, 3):
        return matrix_to_rotvec(x.reshape(b, joints, 3, 3)).reshape(b, joints * 3)
    return x.reshape(b, joints * 3)


class MeshReconstructor:
    """Detector + MANO regressor + MANO layer -> the hand sidecar's arrays for a stack of frames (module
    docstring); a :class:`gala_exp.hands.landmarks.HandReconstructor`.

    Args:
        detector: a :class:`HandDetector`.
        regressor: a :class:`MeshRegressor` (right hands; left ones arrive mirrored).
        mano: the right hand's :class:`gala_exp.hands.mano.ManoModel` (the user's ``MANO_RIGHT.pkl``), or its path.
        crop_size, rescale, aspect: the patch (:func:`patch_box`, :func:`crop_patches`).
        min_score: detections below it are dropped.
        batch_size: patches per regressor call.
    """

    def __init__(self, detector: HandDetector, regressor: MeshRegressor, mano: Any, *, crop_size: int = 256,
                 rescale: float = 2.0, aspect: tuple[float, float] = (192.0, 256.0), min_score: float = 0.3,
                 batch_size: int = 16) -> None:
        from gala_exp.hands.mano import ManoModel

        if isinstance(mano, (str, Path)):
            mano = ManoModel.load(mano, side="right")
        if getattr(mano, "side", None) != "right":
            raise ValueError("the regressor predicts right hands (left ones mirrored): give the right MANO model")
        if crop_size < 8 or rescale <= 0 or not 0 <= min_score < 1 or batch_size < 1:
            raise ValueError(f"bad patch settings: crop_size={crop_size}, rescale={rescale}, "
                             f"min_score={min_score}, batch_size={batch_size}")
        self.detector, self.regressor, self.mano = detector, regressor, mano
        self.crop_size, self.rescale, self.aspect = int(crop_size), float(rescale), tuple(map(float, aspect))
        self.min_score, self.batch_size = float(min_score), int(batch_size)

    topology = "mano"

    def faces(self) -> np.ndarray:
        return self.mano.faces.cpu().numpy()

    def __call__(self, frames: np.ndarray, K: np.ndarray) -> dict[str, np.ndarray]:
        """(T, H, W, 3) uint8 RGB frames and (3, 3) intrinsics -> ``vertices`` (T, 2, 778, 3) and ``keypoints``
        (T, 2, 21, 3) in the camera frame (metres: MANO's unit), MANO's ``faces`` (F, 3) (a left hand is the
        mirrored right one: its winding is reversed, its areas are not), ``valid`` (T, 2) and the detector's
        ``score`` (T, 2); slot 0 is the left hand, 1 the right; zeros where no hand was found."""
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
            raise ValueError(f"frames must be (T, H, W, 3) uint8 RGB, got {frames.dtype} {frames.shape}")
        K = np.asarray(K, float)
        if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError(f"K must be a finite (3, 3) intrinsics matrix with positive focal lengths, got {K}")
        T = len(frames)
        V = self.mano.num_vertices
        out = {"vertices": np.zeros((T, 2, V, 3), np.float32), "keypoints": np.zeros((T, 2, 21, 3)),
               "valid": np.zeros((T, 2), bool), "score": np.zeros((T, 2))}
        jobs = []  # (frame, slot, centre x, centre y, side)
        for t, frame in enumerate(frames):
            best: dict[int, Detection] = {}
            for d in self.detector(frame):
                slot = int(bool(d.is_right))
                if d.score >= self.min_score and (slot not in best or d.score > best[slot].score):
                    best[slot] = d
            for slot, d in sorted(best.items()):
                jobs.append((t, slot, *patch_box(d.box, rescale=self.rescale, aspect=self.aspect)))
                out["score"][t, slot] = d.score
        for start in range(0, len(jobs), self.batch_size):
            chunk = jobs[start:start + self.batch_size]
            self._solve(frames, chunk, K, out)
        return {**out, "faces": self.faces()}

    def _solve(self, frames: np.ndarray, chunk: list, K: np.ndarray, out: dict) -> None:
        left = [slot == 0 for _, slot, *_ in chunk]
        patches = torch.cat([crop_patches(frames[t], [(cx, cy, side)], [slot == 0], size=self.crop_size)
                             for t, slot, cx, cy, side in chunk])
        with torch.no_grad():
            pred = self.regressor(patches)
        b = len(chunk)
        for key in ("global_orient", "hand_pose", "betas", "pred_cam"):
            if key not in pred:
                raise ValueError(f"the regressor's output lacks {key!r} (it has {sorted(pred)})")
        go = _axis_angle(pred["global_orient"], 1)
        pose = _axis_angle(pred["hand_pose"], 15)
        betas = torch.as_tensor(pred["betas"], dtype=torch.float64).reshape(b, -1)
        cam = torch.as_tensor(pred["pred_cam"], dtype=torch.float64).reshape(b, 3).cpu().numpy().copy()
        hand = self.mano(go, pose, betas)  # the right hand in the network's frame, no translation
        verts, kps = hand["vertices"].cpu().numpy(), hand["keypoints"].cpu().numpy()
        mirror = np.where(np.asarray(left), -1.0, 1.0)
        verts[..., 0] *= mirror[:, None]
        kps[..., 0] *= mirror[:, None]
        cam[:, 1] *= mirror  # the patch was mirrored: so was its camera's x offset
        centre = np.array([[cx, cy] for _, _, cx, cy, _ in chunk])
        side = np.array([s for *_, s in chunk])
        trans = perspective_translation(cam, centre, side, K)
        for i, (t, slot, *_) in enumerate(chunk):
            if not (np.all(np.isfinite(verts[i])) and np.all(np.isfinite(trans[i]))):
                raise ValueError(f"frame {t}, {'right' if slot else 'left'} hand: the regressor gave non-finite "
                                 "values")
            out["vertices"][t, slot] = verts[i] + trans[i]
            out["keypoints"][t, slot] = kps[i] + trans[i]
            out["valid"][t, slot] = True


class WiLoR(MeshReconstructor):
    """WiLoR (Potamias et al. 2024) from the user's local files: ``pip install`` WiLoR's package and
    ``ultralytics`` yourself, and point at its checkpoint (``wilor_final.ckpt``), its ``model_config.yaml``, the
    hand detector (``detector.pt``) and your ``MANO_RIGHT.pkl``. Nothing is downloaded. Not run here (module
    docstring)."""

    def __init__(self, checkpoint: str | Path, config: str | Path, detector: str | Path, mano: str | Path, *,
                 device: str = "cpu", min_score: float = 0.3, **kwargs: Any) -> None:
        for name, path in (("checkpoint", checkpoint), ("config", config), ("detector", detector), ("mano", mano)):
            if not Path(path).expanduser().is_file():
                raise FileNotFoundError(f"WiLoR {name}: no file at {path} (WiLoR's weights and MANO's files are "
                                        "the user's own local copies; nothing is downloaded)")
        try:
            from ultralytics import YOLO
            from wilor.models import load_wilor
        except ImportError as e:
            raise ImportError(f"WiLoR needs its own package and ultralytics ({e}); install them from WiLoR's "
                              "repository (github.com/rolpotamias/WiLoR) into this environment") from e
        model, _ = load_wilor(checkpoint_path=str(checkpoint), cfg_path=str(config))
        model = model.to(device).eval()
        yolo = YOLO(str(detector)).to(device)
        super().__init__(_YoloDetector(yolo, min_score), _WiLoRRegressor(model, device), mano,
                         min_score=min_score, **kwargs)


class _YoloDetector:
    """ultralytics' YOLO hand detector as a :class:`HandDetector` (it reads BGR; class 1 is a right hand)."""

    def __init__(self, yolo: Any, conf: float) -> None:
        self.yolo, self.conf = yolo, float(conf)

    def __call__(self, frame: np.ndarray) -> list[Detection]:
        result = self.yolo(np.ascontiguousarray(frame[..., ::-1]), conf=self.conf, verbose=False)[0]
        data = result.boxes.data.cpu().numpy().reshape(-1, 6)  # x0, y0, x1, y1, score, class
        return [Detection(tuple(map(float, r[:4])), bool(round(float(r[5]))), float(r[4])) for r in data]


class _WiLoRRegressor:
    """WiLoR's network as a :class:`MeshRegressor`: its batch dict in, its MANO parameters and camera out."""

    def __init__(self, model: Callable, device: str) -> None:
        self.model, self.device = model, device

    def __call__(self, patches: torch.Tensor) -> dict[str, torch.Tensor]:
        out = self.model({"img": patches.to(self.device)})
        p = out["pred_mano_params"]
        return {"global_orient": p["global_orient"].cpu(), "hand_pose": p["hand_pose"].cpu(),
                "betas": p["betas"].cpu(), "pred_cam": out["pred_cam"].cpu()}
