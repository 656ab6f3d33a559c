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

from collections.abc import Mapping
from typing import Any

import numpy as np
from omegaconf import OmegaConf

__all__ = ["DEFAULT_RECONSTRUCTOR", "HAND_ROUTES", "VideoHands", "scaled_intrinsics"]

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

