"""The hand-reconstruction sidecar: per-episode 3D hand meshes and keypoints stored beside a human-video dataset.

A reconstructor (WiLoR, or the mini corpus' synthetic hand) turns each frame of a human video into, per hand,
a mesh of fixed topology (778 vertices for MANO; any fixed topology is allowed), 21 keypoints in OpenPose order,
and a validity flag (the hand was detected). Point clouds are sampled from these meshes on the device at training
time (docs/design.md §4), so only the meshes are stored.

On-disk layout, inside the LeRobot dataset root::

    hands/info.json                                   schema, once per dataset (below)
    hands/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.npz
        schema_version   ()            int64
        vertices_offset  (T, 2, V, 3)  float16  vertex - wrist keypoint, metres
        keypoints        (T, 2, 21, 3) float32  metres, OpenPose hand order (wrist 0, thumb 1-4, index 5-8,
                                                middle 9-12, ring 13-16, pinky 17-20)
        valid            (T, 2)        bool     hand detected; invalid hands are stored as zeros

    Axis 1 is the hand: 0 = left, 1 = right. T is the episode length: frame t of the sidecar is frame_index t
    of the episode (undetected hands are valid=False, never missing rows).

`hands/info.json`::

    {"schema_version": 1, "topology": "mano", "num_vertices": 778, "num_faces": 1538, "faces": [[i, j, k], ...],
     "num_keypoints": 21, "keypoint_layout": "openpose_hand_21", "keypoint_names": [...], "hands": ["left", "right"],
     "frame": "camera", "units": "m", "vertex_storage": "float16 offsets from keypoint 0 (wrist)",
     "chunks_size": 1000, "episode_path": "hands/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.npz",
     "source": "..."}

`frame` is the coordinate frame of all positions: "camera" (OpenCV convention: x right, y down, z forward, the
frame a monocular reconstructor predicts in) or "world". Vertices are stored as float16 offsets from the wrist
rather than absolute positions: a hand spans ~0.2 m, where float16 resolves ~0.06 mm, while absolute camera-frame
coordinates (~1 m) would only resolve ~0.5 mm; keypoints stay float32 (they are small).

Reading never crashes mid-epoch on bad numbers: a hand with any NaN/inf in its vertices or keypoints is marked
invalid (zeroed), counted in `HandSidecar.invalid_counts`, and reported in one log warning per episode.
"""

from __future__ import annotations

import io
import json
import logging
import os
import zipfile
from collections import OrderedDict
from pathlib import Path
from typing import Sequence

import numpy as np

from gala_exp.batch import SIDES
from gala_exp.geometry.hand import NUM_KEYPOINTS, OPENPOSE_KEYPOINT_NAMES

log = logging.getLogger(__name__)

__all__ = [
    "SCHEMA_VERSION",
    "HANDS_DIR",
    "HandSidecarWriter",
    "HandSidecar",
]

SCHEMA_VERSION = 1
SUPPORTED_SCHEMA_VERSIONS = (1,)
HANDS_DIR = "hands"
EPISODE_PATH = "hands/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.npz"
FRAMES = ("camera", "world")
_F16_MAX = float(np.finfo(np.float16).max)


def _atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _check_faces(faces, num_vertices: int | None) -> tuple[np.ndarray, int]:
    faces = np.asarray(faces)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0 or faces.dtype.kind not in "iu":
        raise ValueError(f"faces must be a non-empty integer (F, 3) array, got {faces.dtype} {faces.shape}")
    faces = faces.astype(np.int64)
    if faces.min() < 0:
        raise ValueError(f"faces hold a negative vertex index {faces.min()}")
    n = int(faces.max()) + 1 if num_vertices is None else int(num_vertices)
    if faces.max() >= n:
        raise ValueError(f"faces reference vertex {faces.max()} but the topology has {n} vertices")
    return faces, n


class HandSidecarWriter:
    """Write the hand sidecar of a dataset: `hands/info.json` once, then one file per episode.

        w = HandSidecarWriter(dataset_root, faces=mano_faces, topology="mano", frame="camera", source="WiLoR")
        w.write_episode(ep, vertices (T, 2, V, 3), keypoints (T, 2, 21, 3), valid (T, 2) bool)

    If `hands/info.json` exists it must describe the same topology (same faces), so that several jobs can write
    episodes of one dataset. Shapes are checked here; invalid hands are stored as zeros. Values are stored as
    given otherwise: non-finite numbers in a hand flagged valid are caught by the reader (marked invalid there).
    """

    def __init__(
        self,
        dataset_root: str | os.PathLike,
        faces,
        *,
        topology: str = "mano",
        num_vertices: int | None = None,
        frame: str = "camera",
        units: str = "m",
        source: str | None = None,
        chunks_size: int = 1000,
    ):
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        self.root = Path(dataset_root)
        self.faces, self.num_vertices = _check_faces(faces, num_vertices)
        self.chunks_size = int(chunks_size)
        self.info = {
            "schema_version": SCHEMA_VERSION,
            "topology": topology,
            "num_vertices": self.num_vertices,
            "num_faces": int(len(self.faces)),
            "faces": self.faces.tolist(),
            "num_keypoints": NUM_KEYPOINTS,
            "keypoint_layout": "openpose_hand_21",
            "keypoint_names": list(OPENPOSE_KEYPOINT_NAMES),
            "hands": list(SIDES),
            "frame": frame,
            "units": units,
            "vertex_storage": "float16 offsets from keypoint 0 (wrist)",
            "chunks_size": self.chunks_size,
            "episode_path": EPISODE_PATH,
            "source": source,
        }
        info_path = self.root / HANDS_DIR / "info.json"
        if info_path.is_file():
            old = HandSidecar(self.root)  # checks its schema version
            if (old.topology, old.num_vertices) != (topology, self.num_vertices) or not np.array_equal(
                old.faces, self.faces
            ):
                raise ValueError(f"{info_path} describes topology {old.topology!r} with {old.num_vertices} "
                                 f"vertices and other faces; refusing to mix topologies in one sidecar")
            self.chunks_size = old.chunks_size
        else:
            _atomic_write(info_path, (json.dumps(self.info, indent=2) + "\n").encode())

    def episode_path(self, episode_index: int) -> Path:
        return self.root / EPISODE_PATH.format(episode_chunk=int(episode_index) // self.chunks_size,
                                               episode_index=int(episode_index))

    def write_episode(self, episode_index: int, vertices, keypoints, valid=None) -> Path:
        """Store one episode. vertices: (T, 2, V, 3), keypoints: (T, 2, 21, 3) float, metres, in the sidecar's
        frame; valid: (T, 2) bool (default all True). Returns the file written (atomically)."""
        v = np.asarray(vertices, dtype=np.float32)
        k = np.asarray(keypoints, dtype=np.float32)
        if v.ndim != 4 or v.shape[1:] != (2, self.num_vertices, 3):
            raise ValueError(f"episode {episode_index}: vertices must be (T, 2, {self.num_vertices}, 3), got "
                             f"{v.shape}")
        t = v.shape[0]
        if t == 0:
            raise ValueError(f"episode {episode_index}: no frames")
        if k.shape != (t, 2, NUM_KEYPOINTS, 3):
            raise ValueError(f"episode {episode_index}: keypoints must be ({t}, 2, {NUM_KEYPOINTS}, 3) to match "
                             f"vertices, got {k.shape}")
        valid = np.ones((t, 2), dtype=bool) if valid is None else np.asarray(valid)
        if valid.shape != (t, 2) or valid.dtype != np.bool_:
            raise ValueError(f"episode {episode_index}: valid must be bool ({t}, 2), got {valid.dtype} "
                             f"{valid.shape}")
        offsets = v - k[:, :, :1, :]
        offsets[~valid] = 0.0
        k = np.where(valid[:, :, None, None], k, 0.0).astype(np.float32)
        finite = np.isfinite(offsets)
        if np.abs(offsets[finite]).max(initial=0.0) > _F16_MAX:
            raise ValueError(f"episode {episode_index}: a vertex lies {np.abs(offsets[finite]).max():.3g} from "
                             f"its wrist, beyond float16 storage; positions must be in metres")
        buf = io.BytesIO()
        np.savez_compressed(buf, schema_version=np.int64(SCHEMA_VERSION), vertices_offset=offsets.astype(np.float16),
                            keypoints=k, valid=valid)
        path = self.episode_path(episode_index)
        _atomic_write(path, buf.getvalue())
        return path


class HandSidecar:
    """Read a dataset's hand sidecar (see the module docstring for the layout).

    Attributes: root, info (hands/info.json), faces (F, 3) int64, num_vertices, topology, frame, units,
    keypoint_names, invalid_counts {episode: hands marked invalid for non-finite values}.

    Decoded episodes are kept (least recently used evicted) up to `cache_mb` of float32 arrays and, when given,
    `cache_episodes` episodes. By bytes, not by count: training draws episodes at random, and a few-episode cache
    (the old 8) missed most draws, re-inflating a compressed npz per sample (~13 ms on the mini corpus).
    """

    def __init__(self, dataset_root: str | os.PathLike, *, cache_episodes: int | None = None,
                 cache_mb: float = 256):
        self.root = Path(dataset_root)
        info_path = self.root / HANDS_DIR / "info.json"
        if not info_path.is_file():
            raise FileNotFoundError(f"no hand sidecar: {info_path} is missing")
        try:
            info = json.loads(info_path.read_text())
        except json.JSONDecodeError as e:
            raise ValueError(f"corrupt JSON in {info_path}: {e}") from e
        version = info.get("schema_version")
        if version not in SUPPORTED_SCHEMA_VERSIONS:
            raise ValueError(f"{info_path}: hand sidecar schema_version {version!r} is not supported "
                             f"(supported: {list(SUPPORTED_SCHEMA_VERSIONS)})")
        self.info = info
        self.faces, self.num_vertices = _check_faces(info["faces"], info["num_vertices"])
        self.topology = info["topology"]
        self.frame = info["frame"]
        self.units = info.get("units", "m")
        self.keypoint_names = tuple(info["keypoint_names"])
        self.chunks_size = int(info.get("chunks_size", 1000))
        self.episode_template = info.get("episode_path", EPISODE_PATH)
        self.invalid_counts: dict[int, int] = {}
        self._cache: OrderedDict[int, dict] = OrderedDict()
        self._cache_episodes = cache_episodes
        self._cache_max_bytes, self._cache_bytes = int(cache_mb * 2**20), 0

    def episode_path(self, episode_index: int) -> Path:
        return self.root / self.episode_template.format(episode_chunk=int(episode_index) // self.chunks_size,
                                                        episode_index=int(episode_index))

    def has_episode(self, episode_index: int) -> bool:
        return self.episode_path(episode_index).is_file()

    def episode(self, episode_index: int) -> dict[str, np.ndarray]:
        """-> {"vertices": (T, 2, V, 3) float32, "keypoints": (T, 2, 21, 3) float32, "valid": (T, 2) bool}.

        Hands with non-finite values are returned invalid and zeroed (one warning per episode). Arrays are
        shared with the cache: copy before modifying in place.
        """
        ep = int(episode_index)
        hit = self._cache.get(ep)
        if hit is not None:
            self._cache.move_to_end(ep)
            return hit
        out = self._load(ep)
        self._cache[ep] = out
        self._cache_bytes += sum(a.nbytes for a in out.values())
        while len(self._cache) > 1 and (self._cache_bytes > self._cache_max_bytes or (
                self._cache_episodes is not None and len(self._cache) > self._cache_episodes)):
            _, old = self._cache.popitem(last=False)
            self._cache_bytes -= sum(a.nbytes for a in old.values())
        return out

    def frames(self, episode_index: int, frame_indices: Sequence[int] | np.ndarray) -> dict[str, np.ndarray]:
        """The same dict for `frame_indices` (positions in the episode) -> leading axis len(frame_indices)."""
        ep = self.episode(episode_index)
        fi = np.asarray(frame_indices, dtype=np.int64).reshape(-1)
        t = len(ep["valid"])
        if fi.size and (fi.min() < 0 or fi.max() >= t):
            raise IndexError(f"frame indices {fi.min()}..{fi.max()} outside the {t} frames of hand episode "
                             f"{episode_index} ({self.episode_path(episode_index)})")
        return {k: v[fi] for k, v in ep.items()}

    def _load(self, ep: int) -> dict[str, np.ndarray]:
        path = self.episode_path(ep)
        if not path.is_file():
            raise FileNotFoundError(f"hand sidecar file missing for episode {ep}: {path}")
        try:
            with np.load(path) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"corrupt hand sidecar file {path}: {e}") from e
        missing = {"schema_version", "vertices_offset", "keypoints", "valid"} - set(data)
        if missing:
            raise ValueError(f"{path}: missing arrays {sorted(missing)}")
        version = int(data["schema_version"])
        if version not in SUPPORTED_SCHEMA_VERSIONS:
            raise ValueError(f"{path}: hand sidecar schema_version {version} is not supported "
                             f"(supported: {list(SUPPORTED_SCHEMA_VERSIONS)})")
        off, kp, valid = data["vertices_offset"], data["keypoints"], data["valid"].astype(bool)
        t = len(valid)
        if off.shape != (t, 2, self.num_vertices, 3) or kp.shape != (t, 2, NUM_KEYPOINTS, 3) or valid.shape != (t, 2):
            raise ValueError(f"{path}: shapes vertices_offset {off.shape}, keypoints {kp.shape}, valid {valid.shape} "
                             f"do not match the sidecar's topology ({self.num_vertices} vertices, "
                             f"{NUM_KEYPOINTS} keypoints)")
        kp = kp.astype(np.float32)
        verts = off.astype(np.float32) + kp[:, :, :1, :]
        finite = np.isfinite(verts).all(axis=(2, 3)) & np.isfinite(kp).all(axis=(2, 3))  # (T, 2)
        bad = valid & ~finite
        n_bad = int(bad.sum())
        if n_bad:
            self.invalid_counts[ep] = n_bad
            log.warning("%s: %d hand(s) with non-finite vertices/keypoints marked invalid in episode %d",
                        path, n_bad, ep)
        valid = valid & finite
        verts[~valid] = 0.0
        kp[~valid] = 0.0
        return {"vertices": verts, "keypoints": kp, "valid": valid}
