"""The video route of the human converters (App. A-a's: hands reconstructed from the episode's own frames, App. F's
camera-based variants), beside their annotation routes (HOI4D's MANO pickles, EgoDex's ARKit joints).

A converter built with ``hands="video"`` and a ``reconstructor`` config (a :class:`HandReconstructor`'s
``_target_`` and arguments: ``gala_exp.hands.landmarks.LandmarkReconstructor`` — MediaPipe + the procedural hand,
the embedded default when none is given — or ``gala_exp.hands.mesh_regressor.WiLoR`` with the user's files) runs
it on the frames it decoded, at the stored size, with the release's intrinsics scaled to that size from the one
they refer to (``intrinsics_size``: EgoDex's and HOI4D's 1920 x 1080 colour cameras); the release's own annotation is
then a check, not the output: where both have a hand, the episode's manifest records their keypoint distance
(``video_vs_annotation_mm_median``) and each route's hand count. The reconstructor is built once per worker (a
Ray actor holds it; a GPU one where the engine gives it a GPU) and never pickled: the converter carries its
config only.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

__all__ = ["DEFAULT_RECONSTRUCTOR", "HAND_ROUTES", "MANIFEST", "VideoHands", "reconstruct_dataset", "scaled_intrinsics"]

#: the manifest :func:`reconstruct_dataset` keeps beside the sidecar it writes
MANIFEST = "hands/reconstruction.json"

#: where a human converter's hands come from
HAND_ROUTES = ("annotations", "video")
#: the video route's reconstructor when none is given: MediaPipe's landmarks, the procedural hand fitted to them
DEFAULT_RECONSTRUCTOR = {"_target_": "gala_exp.hands.landmarks.LandmarkReconstructor", "route": "lift"}


def scaled_intrinsics(K: np.ndarray, release_wh: tuple[int, int], stored_wh: tuple[int, int]) -> np.ndarray:
    """The (3, 3) intrinsics of frames resized from ``release_wh`` (width, height) to ``stored_wh``: focal lengths
    scale with the axis, the principal point as a pixel-centre coordinate ((c + 1/2) s - 1/2)."""
    K = np.asarray(K, float)
    sx, sy = stored_wh[0] / release_wh[0], stored_wh[1] / release_wh[1]
    out = K.copy()
    out[0, 0], out[0, 1], out[1, 1] = K[0, 0] * sx, K[0, 1] * sx, K[1, 1] * sy
    out[0, 2], out[1, 2] = (K[0, 2] + 0.5) * sx - 0.5, (K[1, 2] + 0.5) * sy - 0.5
    return out


class VideoHands:
    """A converter's hand route (module docstring): ``route`` in :data:`HAND_ROUTES`, ``reconstructor`` the
    config of the video route's :class:`gala_exp.hands.landmarks.HandReconstructor`, ``intrinsics_size`` the
    (width, height) of the frames the release's intrinsics describe."""

    def __init__(self, route: str = "annotations", reconstructor: Mapping[str, Any] | None = None,
                 intrinsics_size: tuple[int, int] = (1920, 1080)) -> None:
        if route not in HAND_ROUTES:
            raise ValueError(f"hands must be one of {HAND_ROUTES}, got {route!r}")
        if reconstructor is not None and not isinstance(reconstructor, Mapping):
            raise ValueError(f"reconstructor: a config mapping with a _target_, got {type(reconstructor).__name__}")
        config = None if reconstructor is None else OmegaConf.to_container(OmegaConf.create(reconstructor),
                                                                           resolve=True)
        if route == "video" and config is None:
            config = dict(DEFAULT_RECONSTRUCTOR)
        if route == "video" and not config.get("_target_"):
            raise ValueError(f"hands=video needs a reconstructor config with a _target_, got {config}")
        w, h = (int(v) for v in intrinsics_size)
        if w <= 0 or h <= 0:
            raise ValueError(f"intrinsics_size must be a positive (width, height), got {intrinsics_size}")
        self.route, self.config, self.intrinsics_size = route, config, (w, h)
        self._built = None

    @property
    def video(self) -> bool:
        return self.route == "video"

    def settings(self) -> dict:
        """What changes the output (a unit's digest)."""
        return {"hands": self.route, "reconstructor": self.config if self.video else None,
                "intrinsics_size": list(self.intrinsics_size) if self.video else None}

    def sidecar(self, release: str) -> dict:
        """The hand sidecar's description on the video route (the reconstructor's topology)."""
        return {"topology": self.reconstructor().topology, "frame": "camera",
                "source": f"reconstructed from {release}'s video ({self.config['_target_']})"}

    def reconstructor(self):
        """The reconstructor, built on first use in this process."""
        if self._built is None:
            import hydra

            self._built = hydra.utils.instantiate(self.config, _convert_="all")
        return self._built

    def __getstate__(self) -> dict:  # a worker builds its own
        return {**self.__dict__, "_built": None}

    def __call__(self, frames: np.ndarray, K_release: np.ndarray) -> dict:
        """The reconstructor on ``frames`` (T, H, W, 3) with the release's intrinsics scaled to their size:
        ``vertices`` (float32), ``keypoints``, ``valid`` and ``checks`` (hands found)."""
        h, w = frames.shape[1:3]
        out = self.reconstructor()(frames, scaled_intrinsics(K_release, self.intrinsics_size, (w, h)))
        valid = np.asarray(out["valid"], bool)
        for key, shape in (("vertices", (len(frames), 2)), ("keypoints", (len(frames), 2, 21, 3)),
                           ("valid", (len(frames), 2))):
            if np.shape(out[key])[:len(shape)] != shape:
                raise ValueError(f"the reconstructor's {key} is {np.shape(out[key])}, want {shape} first")
        return {"vertices": np.asarray(out["vertices"], np.float32), "keypoints": np.asarray(out["keypoints"]),
                "valid": valid, "checks": {"video_hands": int(valid.sum()),
                                           "video_detection_rate": float(valid.mean()) if valid.size else 0.0}}

    @staticmethod
    def compare(video: dict, keypoints: np.ndarray, valid: np.ndarray) -> dict:
        """Checks of the video route against the release's annotation: hands in each, and the median / 90th
        percentile keypoint distance (mm) where both have the hand."""
        both = video["valid"] & np.asarray(valid, bool)
        checks = {"annotation_hands": int(np.sum(valid)), "both_hands": int(both.sum())}
        if both.any():
            d = np.linalg.norm(video["keypoints"][both] - np.asarray(keypoints)[both], axis=-1) * 1000.0
            checks.update({"video_vs_annotation_mm_median": float(np.median(d)),
                           "video_vs_annotation_mm_p90": float(np.percentile(d, 90))})
        return checks



def reconstruct_dataset(root: str | os.PathLike, out: str | os.PathLike, K: np.ndarray, *,
                        reconstructor: Mapping[str, Any] | None = None, camera: str | None = None,
                        progress: bool = True) -> dict:
    """The human-video LeRobot dataset ``root`` again at ``out``, its hand sidecar replaced by ``reconstructor``'s
    hands (a config, default :data:`DEFAULT_RECONSTRUCTOR`) from every frame of ``camera`` (default its first video)
    with ``K``, the (3, 3) intrinsics of the stored frames: what a user runs to train or probe on reconstructed
    instead of annotated hands, every other byte the same. ``meta/`` is copied (small, and the dataset's own);
    every other entry of ``root`` but ``hands/`` (``data/``, ``videos/``) is linked, not copied.

    Resumable: ``out/hands/reconstruction.json`` (:data:`MANIFEST`) records the settings and each finished
    episode; a re-run skips those and does the rest, and refuses an ``out`` made from other settings. Returns the
    manifest: per episode its frames, hands found and seconds, and the totals.
    """
    from tqdm import tqdm

    from gala_exp.lerobot import open_dataset
    from gala_exp.lerobot.hands import HANDS_DIR, HandSidecarWriter
    from gala_exp.prepare.units import write_json

    root, out = Path(root).resolve(), Path(out).absolute()
    if out == root or root in out.parents:
        raise ValueError(f"reconstruct_dataset: out {out} must lie outside the dataset {root}")
    reader = open_dataset(str(root))
    key = camera or reader.video_keys[0]
    if key not in reader.all_video_keys:
        raise KeyError(f"reconstruct_dataset: camera {key!r} is not a video of {root}: {reader.all_video_keys}")
    K = np.asarray(K, float)
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise ValueError(f"reconstruct_dataset: K must be a finite (3, 3) matrix, got {K.shape}")
    H, W = reader.features[key]["shape"][:2]
    hands = VideoHands("video", reconstructor, intrinsics_size=(int(W), int(H)))  # K is already the frames'
    settings = {"source_root": str(root), "camera": key, "K": K.tolist(), "reconstructor": hands.config}
    manifest_path = out / MANIFEST
    manifest = {**settings, "episodes": {}}
    if manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        differ = [k for k in settings if old.get(k) != settings[k]]
        if differ:
            raise ValueError(f"reconstruct_dataset: {out} was made with other {differ}; write to another folder "
                             "or remove it")
        manifest["episodes"] = dict(old.get("episodes", {}))
    out.mkdir(parents=True, exist_ok=True)
    for entry in sorted(root.iterdir()):
        if entry.name == HANDS_DIR:
            continue
        target = out / entry.name
        if entry.name == "meta":
            shutil.copytree(entry, target, dirs_exist_ok=True)
        elif target.is_symlink() or target.exists():
            if not target.is_symlink() or Path(os.readlink(target)) != entry:
                raise ValueError(f"reconstruct_dataset: {target} exists and is not a link to {entry}")
        else:
            target.symlink_to(entry, target_is_directory=entry.is_dir())

    rec = hands.reconstructor()
    writer = HandSidecarWriter(out, rec.faces(), topology=rec.topology, frame="camera",
                               source=f"reconstructed from {root}'s {key} ({hands.config['_target_']})")
    todo = [e for e in reader.episodes if str(e.episode_index) not in manifest["episodes"]
            or not writer.episode_path(e.episode_index).is_file()]
    for e in tqdm(todo, desc="hands from video", unit="episode", disable=not progress):
        t0 = time.perf_counter()
        frames = reader.get_video_frames(e.episode_index, np.arange(e.length), key)
        got = hands(frames, K)
        writer.write_episode(e.episode_index, got["vertices"], got["keypoints"], got["valid"])
        manifest["episodes"][str(e.episode_index)] = {"frames": int(e.length), "hands_found": int(got["valid"].sum()),
                                                      "seconds": round(time.perf_counter() - t0, 3)}
        write_json(manifest_path, manifest)
    eps = manifest["episodes"].values()
    manifest["totals"] = {"episodes": len(manifest["episodes"]), "frames": sum(v["frames"] for v in eps),
                          "hands_found": sum(v["hands_found"] for v in eps),
                          "seconds": round(sum(v["seconds"] for v in eps), 1)}
    write_json(manifest_path, manifest)
    return manifest
