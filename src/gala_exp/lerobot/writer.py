"""Write a LeRobot dataset as lerobot writes it: v3.0 (what lerobot writes today) or GR00T-style v2.0 / v2.1.

Atomic file by file, `meta/info.json` last, so an interrupted write never looks like a valid dataset. Where the
files go is the layout's business (`layouts.layout_for(version)`); this module checks and converts the episodes.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from gala_exp.lerobot.fileio import atomic_write_json
from gala_exp.lerobot.format import (
    DEFAULT_CHUNKS_SIZE,
    DEFAULT_DATA_FILE_SIZE_IN_MB,
    DEFAULT_FEATURES,
    DEFAULT_VIDEO_FILE_SIZE_IN_MB,
    INFO_PATH,
)
from gala_exp.lerobot.layouts import layout_for
from gala_exp.lerobot.stats import aggregate_stats, compute_episode_stats
from gala_exp.lerobot.video import EncodedVideo, encode_video, probe_video

__all__ = ["EncodedEpisodeVideo", "LeRobotWriter", "encode_episode_video"]


@dataclass(frozen=True)
class EncodedEpisodeVideo:
    """One episode's camera encoded ahead of the writer (by a conversion worker, in parallel): the mp4 and the
    statistics of its frames. `LeRobotWriter.add_episode` takes it in place of the frames and copies the file in
    (v3.0 remuxes it into the shared video file), so the writer re-encodes nothing."""

    video: EncodedVideo
    stats: dict


def encode_episode_video(path: str | os.PathLike, frames: np.ndarray, fps: float, *, codec: str = "h264",
                         crf: int | None = None, gop: int = 2) -> EncodedEpisodeVideo:
    """Encode one episode's frames (uint8 (T, H, W, 3)) as the writer would, with their statistics."""
    frames = np.asarray(frames)
    enc = encode_video(path, frames, fps, codec=codec, crf=crf, gop=gop)
    return EncodedEpisodeVideo(enc, compute_episode_stats({"v": frames}, {"v": {"dtype": "video"}})["v"])

_ARROW_TYPES = {
    "float32": pa.float32(), "float64": pa.float64(), "float16": pa.float16(),
    "int64": pa.int64(), "int32": pa.int32(), "int16": pa.int16(), "int8": pa.int8(),
    "uint8": pa.uint8(), "bool": pa.bool_(),
}


def _feature_size(name: str, feat: dict) -> int:
    shape = list(feat.get("shape", [1]))
    if len(shape) != 1:
        raise ValueError(f"feature {name!r}: only scalar ([1]) and vector ([n]) numeric features are supported, "
                         f"got shape {shape}")
    return int(shape[0])


def _hf_feature(feat: dict, list_type: str) -> dict:
    """The `datasets` feature descriptor lerobot stores in the parquet `huggingface` metadata."""
    value = {"dtype": feat["dtype"], "_type": "Value"}
    if list(feat.get("shape", [1])) == [1]:
        return value
    # datasets >= 4 (lerobot 0.4.x, v3.0) calls fixed-length lists "List"; datasets 2.x (v2.x era) "Sequence".
    return {"feature": value, "length": int(feat["shape"][0]), "_type": list_type}


class LeRobotWriter:
    """Write a LeRobot dataset: v3.0 (what lerobot writes today) or GR00T-style v2.0 / v2.1.

        w = LeRobotWriter.create(root, fps=15, robot_type="Franka", features={
                "observation.state": {"dtype": "float32", "shape": [8], "names": [...]},
                "action": {"dtype": "float32", "shape": [8], "names": [...]},
                "observation.images.wrist_left": {"dtype": "video", "shape": [H, W, 3],
                                                  "names": ["height", "width", "channel"]}})
        w.add_episode({"observation.state": (T, 8), "action": (T, 8)},
                      videos={"observation.images.wrist_left": uint8 (T, H, W, 3)}, task="close the drawer")
        w.finalize()   # or use `with LeRobotWriter.create(...) as w:`

    The default columns (timestamp = frame_index / fps, frame_index, episode_index, index, task_index) are added
    unless present in `features`; `default_features` restricts which (GR00T's v2.0 data has no frame_index).
    v3.0 files roll over by size like lerobot: an episode goes to a new data (video) file when the current
    file's size plus the episode's would reach `data_files_size_in_mb` (`video_files_size_in_mb`); after
    `chunks_size` files the chunk index advances. As in lerobot, a data episode's size is estimated from the
    current file's bytes per frame, a video episode's is the size of its own encoded mp4. Every file is written
    to a temporary name and renamed; meta/info.json is written last.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        fps: float,
        features: Mapping[str, dict],
        robot_type: str | None = None,
        *,
        version: str = "v3.0",
        chunks_size: int = DEFAULT_CHUNKS_SIZE,
        data_files_size_in_mb: float = DEFAULT_DATA_FILE_SIZE_IN_MB,
        video_files_size_in_mb: float = DEFAULT_VIDEO_FILE_SIZE_IN_MB,
        video_codec: str = "h264",
        crf: int | None = None,
        gop: int = 2,
        modality: Mapping | None = None,
        default_features: Sequence[str] | None = None,
        metadata_buffer_size: int = 10,
        total_episodes: int | None = None,
        show_progress: bool | None = None,
        overwrite: bool = False,
    ):
        self.layout = layout_for(version)  # an unsupported version fails here, before anything is touched
        self.root = Path(root)
        if (self.root / INFO_PATH).exists() and not overwrite:
            raise FileExistsError(f"{self.root / INFO_PATH} exists: refusing to overwrite a dataset "
                                  "(pass overwrite=True to replace it)")
        if overwrite and self.root.exists():
            if not (self.root / INFO_PATH).exists() and any(self.root.iterdir()):
                raise FileExistsError(f"overwrite=True only replaces a LeRobot dataset; {self.root} is a non-empty "
                                      f"folder without {INFO_PATH}")
            shutil.rmtree(self.root)
        self.version, self.fps, self.robot_type = version, fps, robot_type
        self.chunks_size = int(chunks_size)
        self.data_limit = float(data_files_size_in_mb) * 2**20
        self.video_limit = float(video_files_size_in_mb) * 2**20
        self.data_files_size_in_mb, self.video_files_size_in_mb = data_files_size_in_mb, video_files_size_in_mb
        self.video_codec, self.crf, self.gop = video_codec, crf, gop
        self.modality = dict(modality) if modality is not None else None
        self.metadata_buffer_size = int(metadata_buffer_size)

        feats = {k: dict(v) for k, v in features.items()}
        defaults = DEFAULT_FEATURES if default_features is None else {k: DEFAULT_FEATURES[k] for k in default_features}
        for k, v in defaults.items():
            feats.setdefault(k, dict(v))
        for k, f in feats.items():
            if f.get("dtype") not in _ARROW_TYPES and f.get("dtype") != "video":
                raise ValueError(f"feature {k!r}: dtype {f.get('dtype')!r} is not supported by the writer "
                                 f"(numeric {sorted(_ARROW_TYPES)} or 'video')")
            if f["dtype"] == "video" and (len(f["shape"]) != 3 or f["shape"][2] != 3):
                raise ValueError(f"video feature {k!r}: shape must be [H, W, 3], got {f['shape']}")
        self.features = feats
        self.video_keys = [k for k, f in feats.items() if f["dtype"] == "video"]
        self.data_keys = [k for k, f in feats.items() if f["dtype"] != "video"]
        for k in self.data_keys:
            _feature_size(k, feats[k])
        self._auto = {"timestamp", "frame_index", "episode_index", "index", "task_index"}

        self.tasks: dict[str, int] = {}
        self.episode_rows: list[dict] = []
        self._episode_stats: list[dict] = []
        self.num_frames = 0
        self.video_info: dict[str, dict] = {}
        self._finalized = False
        self.scratch = self.root / f".writer-tmp-{os.getpid()}"
        self.scratch.mkdir(parents=True, exist_ok=True)
        self._sink = self.layout.open_sink(self)  # where episodes go as they are added (rolling files in v3.0)
        from tqdm.auto import tqdm

        self._progress = tqdm(total=total_episodes, desc=f"writing {self.root.name}", unit="episode",
                              disable=(not show_progress) if show_progress is not None else None)

    @classmethod
    def create(cls, root, fps, features, robot_type=None, **kwargs) -> LeRobotWriter:
        """Start a new dataset at `root` (see the class docstring for the keyword arguments)."""
        return cls(root, fps, features, robot_type, **kwargs)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.finalize()
        else:
            self.abort()

    # -- episodes -----------------------------------------------------------------------------------------------

    def _task_id(self, task: str) -> int:
        if not isinstance(task, str) or not task:
            raise ValueError(f"tasks must be non-empty strings, got {task!r}")
        return self.tasks.setdefault(task, len(self.tasks))

    def _per_frame(self, value, n: int, what: str) -> list[str]:
        if isinstance(value, str):
            return [value] * n
        value = list(value)
        if len(value) != n:
            raise ValueError(f"{what}: {len(value)} per-frame strings for an episode of {n} frames")
        return value

    def add_episode(
        self,
        frames: Mapping[str, np.ndarray],
        videos: Mapping[str, np.ndarray] | None = None,
        task: str | Sequence[str] | None = None,
        *,
        annotations: Mapping[str, str | Sequence[str]] | None = None,
    ) -> int:
        """Append one episode; returns its episode_index.

        frames: {feature: (T, *shape)} for every declared non-default numeric feature (shape [1] accepts (T,)).
        videos: {video key: uint8 (T, H, W, 3)} for every declared camera, H, W as declared.
        task: the episode's task string, or one per frame. annotations: GR00T `annotation.*` int columns given
        as strings (one, or one per frame), stored as indices into the task table (e.g.
        {"annotation.human.validity": "valid"}).
        """
        if self._finalized:
            raise RuntimeError("add_episode after finalize()")
        if task is None:
            raise ValueError("add_episode needs task= (a string, or one string per frame)")
        videos = dict(videos or {})
        annotations = dict(annotations or {})
        ep = len(self.episode_rows)
        lengths = {v.video.num_frames if isinstance(v, EncodedEpisodeVideo) else len(np.asarray(v))
                   for v in list(frames.values()) + list(videos.values())}
        if len(lengths) != 1:
            raise ValueError(f"episode {ep}: arrays of different lengths {sorted(lengths)} in frames/videos")
        n = lengths.pop()
        if n == 0:
            raise ValueError(f"episode {ep}: no frames")

        cols: dict[str, np.ndarray] = {}
        task_per_frame = self._per_frame(task, n, "task")
        ep_tasks = list(dict.fromkeys(task_per_frame))
        task_idx = np.array([self._task_id(t) for t in task_per_frame], dtype=np.int64)
        for k, v in annotations.items():
            if k not in self.features:
                raise KeyError(f"annotation {k!r} is not a declared feature; declared: {list(self.features)}")
            strings = self._per_frame(v, n, k)
            cols[k] = np.array([self._task_id(s) for s in strings], dtype=np.int64)
            ep_tasks += [s for s in dict.fromkeys(strings) if s not in ep_tasks]
        fi = np.arange(n, dtype=np.int64)
        auto = {"timestamp": fi / self.fps, "frame_index": fi, "episode_index": np.full(n, ep, np.int64),
                "index": self.num_frames + fi, "task_index": task_idx}
        for k in self.data_keys:
            feat = self.features[k]
            if k in frames:
                cols[k] = self._checked(k, frames[k], n, feat)
            elif k in cols:
                continue
            elif k in self._auto:
                cols[k] = auto[k].astype(feat["dtype"])
            else:
                raise ValueError(f"episode {ep}: feature {k!r} missing from frames (declared: {self.data_keys})")
        extra = set(frames) - set(self.data_keys)
        if extra:
            raise ValueError(f"episode {ep}: frames has undeclared keys {sorted(extra)}; declare them in features")
        encoded = {}
        for k in self.video_keys:
            if k not in videos:
                raise ValueError(f"episode {ep}: video {k!r} missing (declared cameras: {self.video_keys})")
            h, w, _ = self.features[k]["shape"]
            if isinstance(videos[k], EncodedEpisodeVideo):
                encoded[k] = videos[k].stats
                self._check_encoded(ep, k, videos[k].video, n, h, w)
                continue
            v = np.asarray(videos[k])
            if v.dtype != np.uint8 or v.shape != (n, h, w, 3):
                raise ValueError(f"episode {ep}: video {k!r} must be uint8 ({n}, {h}, {w}, 3), got "
                                 f"{v.dtype} {v.shape}")
        extra = set(videos) - set(self.video_keys)
        if extra:
            raise ValueError(f"episode {ep}: undeclared cameras {sorted(extra)}")

        stats = compute_episode_stats({**{k: videos[k] for k in self.video_keys if k not in encoded},
                                       **{k: cols[k] for k in self.data_keys}}, self.features)
        stats.update(encoded)
        stats = {k: stats[k] for k in [*self.video_keys, *self.data_keys]}  # the features' order
        row = {"episode_index": ep, "tasks": ep_tasks, "length": n}
        table = self._arrow_table(cols)
        row.update(self._sink.write_episode(ep, table, videos))
        row["stats"] = stats
        self.episode_rows.append(row)
        self.num_frames += n
        self._progress.update(1)
        return ep

    def _check_encoded(self, ep: int, k: str, enc: EncodedVideo, n: int, h: int, w: int) -> None:
        """A pre-encoded episode video must be what this writer would have encoded: frames, size, codec, fps."""
        if not Path(enc.path).is_file():
            raise FileNotFoundError(f"episode {ep}: pre-encoded video {k!r} is missing: {enc.path}")
        got = probe_video(enc.path)
        problems = []
        if enc.num_frames != n:
            problems.append(f"{enc.num_frames} frames for an episode of {n}")
        if (got["height"], got["width"]) != (h, w):
            problems.append(f"{got['width']}x{got['height']} pixels, declared {w}x{h}")
        if got["codec"] != self.video_codec:
            problems.append(f"codec {got['codec']!r}, the writer's is {self.video_codec!r}")
        if got["fps"] is not None and abs(got["fps"] - self.fps) > 1e-3 * self.fps:
            problems.append(f"{got['fps']:g} fps, the dataset's is {self.fps:g}")
        if problems:
            raise ValueError(f"episode {ep}: pre-encoded video {k!r} ({enc.path}) does not fit: " + "; ".join(problems))

    def _checked(self, k: str, value, n: int, feat: dict) -> np.ndarray:
        a = np.asarray(value)
        size = _feature_size(k, feat)
        if size == 1 and a.shape == (n,):
            pass
        elif a.shape == (n, size):
            a = a[:, 0] if size == 1 else a
        else:
            want = f"({n},) or ({n}, 1)" if size == 1 else f"({n}, {size})"
            raise ValueError(f"feature {k!r}: expected shape {want}, got {a.shape}")
        dtype = np.dtype(feat["dtype"])
        if not np.can_cast(a.dtype, dtype, casting="same_kind"):
            raise ValueError(f"feature {k!r}: cannot store {a.dtype} values as {dtype}")
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            bad = np.argwhere(~np.isfinite(a.reshape(n, -1)))[0]
            raise ValueError(f"feature {k!r}: non-finite value at frame {bad[0]}")
        return a.astype(dtype)

    def _arrow_table(self, cols: Mapping[str, np.ndarray]) -> pa.Table:
        arrays, fields = [], []
        for k in self.data_keys:
            feat, a = self.features[k], cols[k]
            t = _ARROW_TYPES[feat["dtype"]]
            if a.ndim == 1:
                arr = pa.array(a, t)
            else:
                arr = pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1), t), a.shape[1])
            arrays.append(arr)
            fields.append(pa.field(k, arr.type))
        hf = {"info": {"features": {k: _hf_feature(self.features[k], self.layout.hf_list_type)
                                     for k in self.data_keys}}}
        schema = pa.schema(fields, metadata={b"huggingface": json.dumps(hf).encode()})
        return pa.Table.from_arrays(arrays, schema=schema)

    # -- finalize -----------------------------------------------------------------------------------------------

    def finalize(self) -> Path:
        """Flush open files and write the metadata (info.json last). Returns the dataset root."""
        if self._finalized:
            return self.root
        if not self.episode_rows:
            raise ValueError(f"{self.root}: no episodes were added")
        self._progress.close()
        meta = self.root / "meta"
        feats = self._features_for_info()
        stats = aggregate_stats([r["stats"] for r in self.episode_rows])
        self._sink.close()
        info = self.layout.write_metadata(self, stats, feats)
        if self.modality is not None:
            atomic_write_json(meta / "modality.json", self.modality)
        shutil.rmtree(self.scratch, ignore_errors=True)
        atomic_write_json(meta / "info.json", info)  # last: its presence marks a complete dataset
        self._finalized = True
        return self.root

    def abort(self) -> None:
        """Stop without writing metadata; temporary files are removed (the folder is not a valid dataset)."""
        self._progress.close()
        self._sink.abort()
        shutil.rmtree(self.scratch, ignore_errors=True)
        self._finalized = True

    def _features_for_info(self) -> dict:
        out = {}
        for k, f in self.features.items():
            f = dict(f)
            if f["dtype"] == "video":
                f.setdefault("names", ["height", "width", "channel"])
                info = dict(self.video_info.get(k, {}))
                key, value = self.layout.video_info_entry(info)
                f[key] = value
            else:
                f.setdefault("names", None)
            out[k] = f
        return out
