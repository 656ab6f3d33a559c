"""The grain of a conversion: one *unit* (a release's episode: its video, its annotation files) -> one converted
episode in a work folder of its own, reused when its inputs are unchanged.

A unit's digest hashes the converter's name and settings with every input file's path (relative to the release
root), size and modification time: a re-run skips every unit whose work folder holds a result of the same digest
(a killed run resumes where it was; a changed file or setting redoes only what it touches). Contents are not read
for the digest: a 300 GB release would be read twice.

Work folder ``<out>/.work/<digest[:20]>/``::

    result.json               written last (atomic): the unit, its digest, "ok" or the error, frames, seconds,
                              checks (e.g. the reprojection error of the hands), the files below
    video-<camera>.mp4        each camera's episode, encoded as the final dataset's (copied in, never re-encoded)
    videos.json, video_stats.npz   each camera's encoding (lerobot.video.EncodedVideo) and frame statistics
    frames.npz                the numeric per-frame features (state, action, ...) if any
    hands.npz                 vertices (T, 2, V, 3), keypoints (T, 2, 21, 3), valid (T, 2): the hand sidecar's rows
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from gala_exp.lerobot.fileio import atomic_write_bytes

__all__ = ["RESULT", "ConversionError", "Unit", "UnitResult", "load_result", "load_videos", "save_videos", "unit_digest",
           "video_features", "work_dir", "write_json", "write_result"]

RESULT = "result.json"
WORK = ".work"


class ConversionError(ValueError):
    """A unit that cannot be converted; `bad_file` names the input file at fault (relative to the release)."""

    def __init__(self, message: str, bad_file: str | None = None):
        super().__init__(message)
        self.bad_file = bad_file


@dataclass(frozen=True)
class Unit:
    """One episode of a release to convert. `id`: stable and unique within the release (its relative path);
    `files`: every input file, relative to `root`; `task`: the episode's task text; `meta`: converter-specific."""

    id: str
    root: str
    files: tuple[str, ...]
    task: str
    meta: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> Unit:
        return cls(d["id"], d["root"], tuple(d["files"]), d["task"], dict(d.get("meta") or {}))


@dataclass
class UnitResult:
    """What converting a unit gave (`status` "ok" or "error"); stored as the work folder's result.json."""

    unit: str
    digest: str
    status: str
    task: str = ""
    frames: int = 0
    seconds: float = 0.0
    error: str | None = None
    bad_file: str | None = None
    checks: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)  # name -> file in the work folder

    def to_dict(self) -> dict:
        return asdict(self)


def unit_digest(unit: Unit, converter: str, settings: dict[str, Any]) -> str:
    """sha256 over the converter, its settings and each input file's (relative path, size, mtime_ns)."""
    h = hashlib.sha256()
    h.update(json.dumps({"converter": converter, "settings": settings, "unit": unit.id, "task": unit.task,
                         "meta": unit.meta}, sort_keys=True, default=str).encode())
    root = Path(unit.root)
    for rel in sorted(unit.files):
        try:
            st = (root / rel).stat()
            h.update(f"{rel}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
        except FileNotFoundError:
            h.update(f"{rel}\0missing\n".encode())
    return h.hexdigest()


def work_dir(out: str | os.PathLike, digest: str) -> Path:
    return Path(out) / WORK / digest[:20]


def write_json(path: Path, obj) -> None:
    """`obj` as JSON at `path`, atomically (paths and numbers of other types as strings)."""
    atomic_write_bytes(Path(path), (json.dumps(obj, indent=1, default=str) + "\n").encode())


def write_result(folder: Path, result: UnitResult) -> None:
    write_json(folder / RESULT, result.to_dict())


def video_features(camera: str, image_size) -> dict:
    """The LeRobot feature of one camera stored at `image_size` (height, width)."""
    h, w = image_size
    return {camera: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channel"]}}


def load_result(folder: Path, digest: str) -> UnitResult | None:
    """The finished result of this digest in `folder`, or None (absent, unreadable, another digest, or a file it
    names is gone)."""
    path = folder / RESULT
    try:
        d = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if d.get("digest") != digest:
        return None
    r = UnitResult(**d)
    if r.status == "ok" and not all((folder / f).is_file() for f in r.files.values()):
        return None
    return r


def save_videos(folder: Path, videos: dict) -> dict:
    """Record each camera's pre-encoded episode (lerobot.writer.EncodedEpisodeVideo, its mp4 inside `folder`):
    videos.json (the encoding) and video_stats.npz (the statistics, exact). Returns the files for the result."""
    import numpy as np

    if not videos:
        return {}
    meta, stats = {}, {}
    for cam, ev in videos.items():
        v = ev.video
        if Path(v.path).parent.resolve() != folder.resolve():
            raise ValueError(f"{cam}: the episode's mp4 must be written inside its work folder {folder}")
        meta[cam] = {"path": Path(v.path).name, "num_frames": v.num_frames, "height": v.height, "width": v.width,
                     "fps": v.fps, "codec": v.codec, "pix_fmt": v.pix_fmt, "size_bytes": v.size_bytes}
        stats.update({f"{cam}|{k}": np.asarray(a) for k, a in ev.stats.items()})
    write_json(folder / "videos.json", meta)
    np.savez(folder / "video_stats.npz", **stats)
    return {"videos": "videos.json", "video_stats": "video_stats.npz",
            **{f"video:{cam}": m["path"] for cam, m in meta.items()}}


def load_videos(folder: Path) -> dict:
    """The inverse of save_videos: {camera: EncodedEpisodeVideo} with absolute paths."""
    import numpy as np

    from gala_exp.lerobot.video import EncodedVideo
    from gala_exp.lerobot.writer import EncodedEpisodeVideo

    meta = json.loads((folder / "videos.json").read_text())
    with np.load(folder / "video_stats.npz") as z:
        stats = {k: z[k] for k in z.files}
    out = {}
    for cam, m in meta.items():
        enc = EncodedVideo(**{**m, "path": folder / m["path"]})
        out[cam] = EncodedEpisodeVideo(enc, {k.split("|", 1)[1]: a for k, a in stats.items()
                                             if k.split("|", 1)[0] == cam})
    return out
