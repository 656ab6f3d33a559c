"""Read and write LeRobot datasets (codebase v2.0, v2.1, v3.0) with pyarrow and PyAV, without the lerobot package.

Why the project does this itself: `lerobot` cannot share robosuite's environment. Every lerobot release for
Python 3.11 caps torch below 2.11/2.12 and pulls numpy >= 2 (rerun-sdk), while robosuite 1.5.2 pins mink 0.0.5,
which needs numpy < 2; lerobot's dataset module also imports torchvision, which fails beside the torch 2.13 CPU
build (shared/FIELD_NOTES.md). The on-disk format is plain parquet + mp4 + json, so we implement it and prove
compatibility on a dataset lerobot 0.4.4 wrote itself (`shared/reference/lerobot_written/`, with the values
lerobot's reader returned), in `tests/data/test_lerobot_io.py`.

On-disk layouts (`{}` are the templates in `meta/info.json`)::

    v2.0 / v2.1 (one parquet + one mp4 per episode; GR00T uses v2.0)
      meta/info.json  meta/episodes.jsonl  meta/tasks.jsonl  meta/stats.json (v2.0) | episodes_stats.jsonl (v2.1)
      meta/modality.json                         GR00T only: state/action slices per body part
      data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet
      videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4
    v3.0 (many episodes per file; files roll over by size)
      meta/info.json  meta/tasks.parquet  meta/stats.json
      meta/episodes/chunk-{c:03d}/file-{f:03d}.parquet   one row per episode: dataset_from_index/to_index,
                                                         data/chunk_index|file_index, and per camera
                                                         videos/{key}/chunk_index|file_index|from_timestamp|to_timestamp
      data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet
      videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4

Reading: `open_dataset(root)` -> `LeRobotSource`, whose `[i]` returns what `lerobot.LeRobotDataset[i]` returns
(float features as float32 tensors, ints as int64, camera frames as float32 (3, H, W) in [0, 1], `task` as the
string), plus `get_frames` / `get_video_frames` for the few frames per episode a training sample needs.
Writing: `LeRobotWriter` (v3.0 by default, or GR00T-style v2.0 / v2.1), atomic file by file, `meta/info.json`
last, so an interrupted write never looks like a valid dataset.
"""

from __future__ import annotations

import io
import json
import logging
import os
import re
import shutil
from collections import OrderedDict
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gala_exp.data.video import ContainerCache, VideoDecodeError, concat_videos, decode_frames, encode_video

log = logging.getLogger(__name__)

__all__ = [
    "SUPPORTED_VERSIONS",
    "LeRobotFormatError",
    "VideoDecodeError",
    "VideoSpan",
    "EpisodeInfo",
    "LeRobotSource",
    "LeRobotWriter",
    "open_dataset",
    "select_groups",
    "compute_episode_stats",
    "aggregate_stats",
]

SUPPORTED_VERSIONS = ("v2.0", "v2.1", "v3.0")
INFO_PATH = "meta/info.json"

# Columns lerobot adds to every dataset, in the order (and dtypes) lerobot 0.4.4 writes them.
DEFAULT_FEATURES: dict[str, dict] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
# lerobot's defaults (lerobot/datasets/utils.py): 1000 files per chunk, 100 MB data / 200 MB video files.
DEFAULT_CHUNKS_SIZE = 1000
DEFAULT_DATA_FILE_SIZE_IN_MB = 100.0
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 200.0
STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}

_V2_DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
_V2_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
_V3_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_V3_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
_V3_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


class LeRobotFormatError(ValueError):
    """The files exist but are not a LeRobot dataset we can read: unsupported version, corrupt or inconsistent."""


# ----------------------------------------------------------------------------------------------------------------
# Small I/O helpers
# ----------------------------------------------------------------------------------------------------------------


def _tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_json(path: Path, obj: Any) -> None:
    _atomic_write_bytes(path, (json.dumps(obj, indent=4, ensure_ascii=False) + "\n").encode())


def _atomic_write_jsonl(path: Path, rows: Iterable[dict]) -> None:
    _atomic_write_bytes(path, "".join(json.dumps(r, ensure_ascii=False) + "\n" for r in rows).encode())


def _atomic_write_parquet(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp(path)
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise LeRobotFormatError(f"corrupt JSON in {path}: {e}") from e


def _read_jsonl(path: Path) -> list[dict]:
    rows = []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise LeRobotFormatError(f"corrupt JSON on line {n} of {path}: {e}") from e
    return rows


def _read_parquet(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    if not path.is_file():
        raise FileNotFoundError(f"parquet file missing: {path}")
    try:
        return pq.read_table(path, columns=columns)
    except (pa.ArrowException, OSError) as e:
        raise LeRobotFormatError(f"corrupt or unreadable parquet file {path}: {e}") from e


def _to_numpy(arr: pa.Array, name: str, path: Path) -> np.ndarray:
    """One arrow column -> numpy: (N,) scalars, (N, D, ...) for (fixed-size) lists of equal length."""
    if arr.null_count:
        raise LeRobotFormatError(f"{path}: column {name!r} has {arr.null_count} null values")
    t = arr.type
    if pa.types.is_fixed_size_list(t):
        inner = _to_numpy(arr.flatten(), name, path)
        return inner.reshape(len(arr), t.list_size, *inner.shape[1:])
    if pa.types.is_list(t) or pa.types.is_large_list(t):
        lengths = np.unique(arr.value_lengths().to_numpy(zero_copy_only=False))
        if len(arr) and len(lengths) != 1:
            raise LeRobotFormatError(f"{path}: column {name!r} has rows of different lengths {lengths.tolist()}")
        inner = _to_numpy(arr.flatten(), name, path)
        return inner.reshape(len(arr), int(lengths[0]) if len(arr) else 0, *inner.shape[1:])
    if pa.types.is_string(t) or pa.types.is_large_string(t) or pa.types.is_struct(t):
        return np.array(arr.to_pylist(), dtype=object)
    return arr.to_numpy(zero_copy_only=False)


def _table_to_numpy(table: pa.Table, path: Path) -> dict[str, np.ndarray]:
    return {n: _to_numpy(table.column(n).combine_chunks(), n, path) for n in table.column_names}


class _FileCache:
    """Decoded parquet files (column -> numpy), least recently used evicted past `max_bytes`. Fork-safe: numpy
    arrays are plain memory (copy-on-write in workers)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self._items: OrderedDict[Path, dict[str, np.ndarray]] = OrderedDict()
        self._bytes = 0

    def get(self, path: Path) -> dict[str, np.ndarray] | None:
        item = self._items.get(path)
        if item is not None:
            self._items.move_to_end(path)
        return item

    def put(self, path: Path, cols: dict[str, np.ndarray]) -> None:
        self._items[path] = cols
        self._bytes += sum(a.nbytes for a in cols.values())
        while self._bytes > self.max_bytes and len(self._items) > 1:
            _, old = self._items.popitem(last=False)
            self._bytes -= sum(a.nbytes for a in old.values())


# ----------------------------------------------------------------------------------------------------------------
# Reader
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class VideoSpan:
    """Where one episode of one camera lives: the mp4 and the episode's time range inside it (seconds).

    v2.x: one file per episode, `from_timestamp` 0. v3.0: a file holds several episodes back to back.
    """

    path: Path
    from_timestamp: float
    to_timestamp: float | None


@dataclass(frozen=True)
class EpisodeInfo:
    """One row of the per-episode table. Global frame indices are `[dataset_from_index, dataset_to_index)`."""

    episode_index: int
    length: int
    dataset_from_index: int
    dataset_to_index: int
    tasks: tuple[str, ...]
    data_path: Path
    data_row: int  # row of the episode's first frame in `data_path` (0 in v2.x)
    videos: Mapping[str, VideoSpan] = field(default_factory=dict)


def _check_version(root: Path) -> tuple[dict, str]:
    """Read meta/info.json and check its codebase_version before anything else is touched."""
    info_path = root / INFO_PATH
    if not info_path.is_file():
        raise FileNotFoundError(
            f"{root} is not a LeRobot dataset: {info_path} is missing (a dataset folder holds meta/info.json, "
            "meta/, data/ and usually videos/)"
        )
    info = _read_json(info_path)
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version not in SUPPORTED_VERSIONS:
        hint = " (v1.x: convert it with lerobot's conversion script first)" if str(version).startswith("v1") else ""
        raise LeRobotFormatError(
            f"{info_path}: codebase_version {version!r} is not supported; supported: "
            f"{', '.join(SUPPORTED_VERSIONS)}{hint}"
        )
    return info, version


def _resolve_root(root: str | os.PathLike) -> Path:
    path = Path(root).expanduser()
    if not path.exists():
        if isinstance(root, str) and _HUB_ID.match(root):
            raise ValueError(
                f"{root!r} is not an existing folder and looks like a Hugging Face Hub id; gala_exp does not use "
                f"the network. Download the dataset yourself (e.g. `huggingface-cli download --repo-type dataset "
                f"{root} --local-dir <dir>`) and pass the local folder that contains meta/info.json."
            )
        raise FileNotFoundError(f"dataset folder not found: {path} (expected a folder containing {INFO_PATH})")
    if not path.is_dir():
        raise NotADirectoryError(f"dataset root must be a folder containing {INFO_PATH}, got file {path}")
    return path


class LeRobotSource:
    """A LeRobot dataset on local disk, indexable like `lerobot.LeRobotDataset` (see `open_dataset`).

    Attributes:
        root, version ("v2.0" | "v2.1" | "v3.0"), fps (float), features (info.json's dict),
        tasks: {task_index: str}, video_keys: the cameras `[i]` decodes, episodes: tuple[EpisodeInfo] sorted by
        episode_index, num_episodes, num_frames (== len), modality: GR00T's meta/modality.json or None,
        info: the whole info.json, stats (lazy): {feature: {stat: ndarray}}.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        video_keys: Sequence[str] | str | None = None,
        *,
        tolerance_s: float = 1e-4,
        cache_mb: float = 512,
        max_open_videos: int = 16,
    ):
        self.root = _resolve_root(root)
        self.info, self.version = _check_version(self.root)  # first: nothing else is read before this
        self.tolerance_s = float(tolerance_s)
        missing = [k for k in ("features", "fps") if k not in self.info]
        if missing:
            raise LeRobotFormatError(f"{self.root / INFO_PATH}: missing keys {missing}")
        self.features: dict[str, dict] = self.info["features"]
        self.fps = float(self.info["fps"])
        self.chunks_size = int(self.info.get("chunks_size", DEFAULT_CHUNKS_SIZE))
        modality_path = self.root / "meta" / "modality.json"
        self.modality: dict | None = _read_json(modality_path) if modality_path.is_file() else None
        self.all_video_keys = [k for k, f in self.features.items() if f.get("dtype") == "video"]
        self.video_keys = self._resolve_video_keys(video_keys)
        self.tasks = self._read_tasks()
        self.episodes = self._read_episodes()
        self._pos = {ep.episode_index: i for i, ep in enumerate(self.episodes)}
        starts = np.array([ep.dataset_from_index for ep in self.episodes], dtype=np.int64)
        self._by_start = np.argsort(starts, kind="stable")  # global index -> episode, whatever the row order
        self._starts = starts[self._by_start]
        self.num_episodes = len(self.episodes)
        self.num_frames = int(sum(ep.length for ep in self.episodes))
        total = self.info.get("total_frames")
        if total is not None and int(total) != self.num_frames:
            log.warning("%s: info.json total_frames=%s but the episodes hold %d frames; using the episodes",
                        self.root, total, self.num_frames)
        self._check_files_exist()
        self._cache_bytes = int(cache_mb * 2**20)
        self._max_open_videos = max_open_videos
        self._files = _FileCache(self._cache_bytes)
        self._videos = ContainerCache(max_open_videos)
        self._stats: dict | None = None

    # -- metadata -----------------------------------------------------------------------------------------------

    def _resolve_video_keys(self, video_keys) -> list[str]:
        if video_keys is None:
            return list(self.all_video_keys)
        if isinstance(video_keys, str):
            video_keys = [video_keys]
        out = []
        short = {k: v.get("original_key", f"observation.images.{k}")
                 for k, v in ((self.modality or {}).get("video") or {}).items()}
        for k in video_keys:
            k = k if k in self.features else short.get(k, k)  # GR00T short names ("ego_view") allowed
            if k not in self.all_video_keys:
                raise KeyError(
                    f"video key {k!r} is not a video feature of {self.root / INFO_PATH}; available video keys: "
                    f"{self.all_video_keys}"
                )
            out.append(k)
        return out

    def _read_tasks(self) -> dict[int, str]:
        meta = self.root / "meta"
        if self.version == "v3.0":
            path = meta / "tasks.parquet"
            table = _read_parquet(path)
            # lerobot writes a pandas frame indexed by the task string: find the index column from the metadata.
            str_col = None
            md = table.schema.metadata or {}
            if b"pandas" in md:
                for c in json.loads(md[b"pandas"]).get("index_columns", []):
                    if isinstance(c, str) and c in table.column_names:
                        str_col = c
            if str_col is None and "task" in table.column_names:
                str_col = "task"
            if str_col is None or "task_index" not in table.column_names:
                raise LeRobotFormatError(f"{path}: expected a task_index column and the task strings "
                                         f"(as pandas index or a 'task' column), got {table.column_names}")
            idx = table.column("task_index").to_pylist()
            return {int(i): str(s) for i, s in zip(idx, table.column(str_col).to_pylist())}
        path = meta / "tasks.jsonl"
        if not path.is_file():
            raise FileNotFoundError(f"task table missing: {path}")
        return {int(r["task_index"]): r["task"] for r in _read_jsonl(path)}

    def _read_episodes(self) -> tuple[EpisodeInfo, ...]:
        if self.version == "v3.0":
            return self._read_episodes_v3()
        path = self.root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise FileNotFoundError(f"episode table missing: {path}")
        rows = sorted(_read_jsonl(path), key=lambda r: int(r["episode_index"]))
        data_tpl = self.info.get("data_path", _V2_DATA_PATH)
        video_tpl = self.info.get("video_path", _V2_VIDEO_PATH)
        out, start = [], 0
        for r in rows:
            ep, n = int(r["episode_index"]), int(r["length"])
            chunk = ep // self.chunks_size
            videos = {
                k: VideoSpan(self.root / video_tpl.format(episode_chunk=chunk, video_key=k, episode_index=ep),
                             0.0, n / self.fps)
                for k in self.all_video_keys
            }
            data = self.root / data_tpl.format(episode_chunk=chunk, episode_index=ep)
            out.append(EpisodeInfo(ep, n, start, start + n, tuple(r.get("tasks", ())), data, 0, videos))
            start += n
        return tuple(out)

    def _read_episodes_v3(self) -> tuple[EpisodeInfo, ...]:
        files = sorted((self.root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise FileNotFoundError(f"episode table missing: no parquet files under {self.root / 'meta/episodes'}")
        wanted = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                  "dataset_to_index"]
        for k in self.all_video_keys:
            wanted += [f"videos/{k}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")]
        rows: list[dict] = []
        for f in files:
            schema = _read_parquet_schema(f)
            missing = [c for c in wanted if c not in schema.names]
            if missing:
                raise LeRobotFormatError(f"{f}: episode table lacks columns {missing}")
            rows += _read_parquet(f, columns=wanted).to_pylist()
        rows.sort(key=lambda r: r["episode_index"])
        data_tpl = self.info.get("data_path", _V3_DATA_PATH)
        video_tpl = self.info.get("video_path", _V3_VIDEO_PATH)
        # Row of each episode inside its data file: episodes of one file are stored back to back in index order.
        file_first: dict[Path, int] = {}
        for r in rows:
            p = self.root / data_tpl.format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
            file_first[p] = min(file_first.get(p, r["dataset_from_index"]), r["dataset_from_index"])
        out = []
        for r in rows:
            p = self.root / data_tpl.format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
            videos = {}
            for k in self.all_video_keys:
                c, fi = r[f"videos/{k}/chunk_index"], r[f"videos/{k}/file_index"]
                videos[k] = VideoSpan(self.root / video_tpl.format(video_key=k, chunk_index=c, file_index=fi),
                                      float(r[f"videos/{k}/from_timestamp"]), float(r[f"videos/{k}/to_timestamp"]))
            a, b = int(r["dataset_from_index"]), int(r["dataset_to_index"])
            if b - a != int(r["length"]):
                raise LeRobotFormatError(f"{self.root / 'meta/episodes'}: episode {r['episode_index']} has length "
                                         f"{r['length']} but dataset_to_index - dataset_from_index = {b - a}")
            out.append(EpisodeInfo(int(r["episode_index"]), int(r["length"]), a, b, tuple(r["tasks"]), p,
                                   a - file_first[p], videos))
        return tuple(out)

    def _check_files_exist(self) -> None:
        """Fail at open, naming the file, rather than mid-epoch. Existence only: contents are checked on read."""
        seen: set[Path] = set()
        for ep in self.episodes:
            if ep.data_path not in seen:
                seen.add(ep.data_path)
                if not ep.data_path.is_file():
                    raise FileNotFoundError(f"parquet file missing: {ep.data_path} (episode {ep.episode_index})")
            for k in self.video_keys:
                p = ep.videos[k].path
                if p not in seen:
                    seen.add(p)
                    if not p.is_file():
                        raise FileNotFoundError(
                            f"video file missing: {p} (episode {ep.episode_index}, key {k!r}); pass video_keys= "
                            f"to open only some cameras"
                        )

    @property
    def stats(self) -> dict[str, dict[str, np.ndarray]]:
        """Dataset statistics {feature: {min,max,mean,std,count,...: ndarray}} from meta/stats.json, or aggregated
        from meta/episodes_stats.jsonl (v2.1) when there is no stats.json."""
        if self._stats is None:
            path = self.root / "meta" / "stats.json"
            if path.is_file():
                raw = _read_json(path)
                self._stats = {k: {s: np.asarray(v) for s, v in d.items()} for k, d in raw.items()}
            elif (self.root / "meta" / "episodes_stats.jsonl").is_file():
                rows = _read_jsonl(self.root / "meta" / "episodes_stats.jsonl")
                per_ep = [{k: {s: np.asarray(v) for s, v in d.items()} for k, d in r["stats"].items()} for r in rows]
                self._stats = aggregate_stats(per_ep)
            else:
                self._stats = {}
        return self._stats

    def episode(self, episode_index: int) -> EpisodeInfo:
        """The table row of `episode_index` (KeyError if absent)."""
        try:
            return self.episodes[self._pos[int(episode_index)]]
        except KeyError:
            have = (f"episodes {self.episodes[0].episode_index}..{self.episodes[-1].episode_index}"
                    if self.episodes else "no episodes")
            raise KeyError(f"episode {episode_index} not in {self.root} ({have})") from None

    # -- frames -------------------------------------------------------------------------------------------------

    def _columns(self, ep: EpisodeInfo) -> dict[str, np.ndarray]:
        cols = self._files.get(ep.data_path)
        if cols is None:
            cols = _table_to_numpy(_read_parquet(ep.data_path), ep.data_path)
            self._files.put(ep.data_path, cols)
        n = len(next(iter(cols.values()))) if cols else 0
        if ep.data_row + ep.length > n:
            raise LeRobotFormatError(f"{ep.data_path}: {n} rows, but episode {ep.episode_index} needs rows "
                                     f"{ep.data_row}..{ep.data_row + ep.length - 1}")
        if "episode_index" in cols:
            e = cols["episode_index"]
            if e[ep.data_row] != ep.episode_index or e[ep.data_row + ep.length - 1] != ep.episode_index:
                raise LeRobotFormatError(f"{ep.data_path}: rows {ep.data_row}..{ep.data_row + ep.length - 1} do "
                                         f"not belong to episode {ep.episode_index} as the episode table says")
        return cols

    def _check_frames(self, ep: EpisodeInfo, frame_indices) -> np.ndarray:
        fi = np.asarray(frame_indices, dtype=np.int64).reshape(-1)
        if fi.size and (fi.min() < 0 or fi.max() >= ep.length):
            raise IndexError(f"frame indices {fi.min()}..{fi.max()} outside episode {ep.episode_index} "
                             f"(length {ep.length})")
        return fi

    def get_frames(self, episode_index: int, frame_indices, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Numeric columns at `frame_indices` (positions in the episode) of one episode -> {key: (T, ...) array}.

        Arrays keep their stored dtype (e.g. float64 GR00T state). `keys` default: every numeric column, plus
        `frame_index` / `index` / `episode_index` derived from the position when a dataset lacks them (v2.0);
        other columns (strings, parquet-stored images) come as object arrays when asked for by name.
        """
        ep = self.episode(episode_index)
        fi = self._check_frames(ep, frame_indices)
        cols = self._columns(ep)
        rows = ep.data_row + fi
        derived = {"frame_index": fi, "index": ep.dataset_from_index + fi,
                   "episode_index": np.full(len(fi), ep.episode_index, dtype=np.int64)}
        available = list(cols) + [k for k in derived if k not in cols]
        numeric = [k for k in available if k in derived or cols[k].dtype != object]
        out = {}
        for k in keys if keys is not None else numeric:
            if k in cols:
                out[k] = cols[k][rows]
            elif k in derived:
                out[k] = derived[k]
            else:
                raise KeyError(f"column {k!r} not in {ep.data_path}; available: {available}")
        return out

    def _timestamps(self, ep: EpisodeInfo, fi: np.ndarray) -> np.ndarray:
        cols = self._columns(ep)
        if "timestamp" in cols:
            return cols["timestamp"][ep.data_row + fi].astype(np.float64).reshape(-1)
        return fi / self.fps

    def get_video_frames(self, episode_index: int, frame_indices, video_key: str) -> np.ndarray:
        """Camera frames of one episode -> `(T, H, W, 3) uint8`, decoding only what is needed.

        The frame's timestamp (data column, as lerobot queries it) plus the episode's `from_timestamp` in the file
        is looked up by seeking to the nearest keyframe before it (see `video.decode_frames`).
        """
        if video_key not in self.all_video_keys:
            raise KeyError(f"video key {video_key!r} not in {self.root / INFO_PATH}; available video keys: "
                           f"{self.all_video_keys}")
        ep = self.episode(episode_index)
        fi = self._check_frames(ep, frame_indices)
        span = ep.videos[video_key]
        ts = span.from_timestamp + self._timestamps(ep, fi)
        return decode_frames(span.path, ts, tolerance_s=self.tolerance_s, cache=self._videos)

    def __len__(self) -> int:
        return self.num_frames

    def __getitem__(self, i: int) -> dict[str, Any]:
        """Frame `i` (global index) as `lerobot.LeRobotDataset[i]` returns it.

        Returns {feature: tensor} — float features float32 (shape `shape` from info.json, scalars 0-d), ints
        int64, bools bool — every selected camera as float32 (3, H, W) in [0, 1], and `task` (str). GR00T
        `annotation.*` columns stay integer task indices (resolve them with `self.tasks`).
        """
        import torch

        n = self.num_frames
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for {n} frames")
        i = int(i) % n
        ep = self.episodes[self._by_start[np.searchsorted(self._starts, i, side="right") - 1]]
        j = i - ep.dataset_from_index
        cols = self._columns(ep)
        row = ep.data_row + j
        item: dict[str, Any] = {}
        for k, col in cols.items():
            feat = self.features.get(k, {})
            if feat.get("dtype") == "image":
                item[k] = _decode_image_cell(col[row], k, ep.data_path)
            else:
                item[k] = _to_tensor(col[row], torch)
        if "frame_index" not in item:
            item["frame_index"] = torch.tensor(j)
        if "index" not in item:
            item["index"] = torch.tensor(i)
        if "episode_index" not in item:
            item["episode_index"] = torch.tensor(ep.episode_index)
        if "timestamp" not in item:
            item["timestamp"] = torch.tensor(j / self.fps, dtype=torch.float32)
        for k in self.video_keys:
            span = ep.videos[k]
            ts = span.from_timestamp + float(item["timestamp"])
            frame = decode_frames(span.path, [ts], tolerance_s=self.tolerance_s, cache=self._videos)[0]
            item[k] = torch.from_numpy(frame).permute(2, 0, 1).float().div_(255.0)
        if "task_index" in item:
            item["task"] = self.tasks[int(item["task_index"])]
        return item

    def close(self) -> None:
        self._videos.close()

    def __getstate__(self):  # DataLoader workers (spawn) get metadata only; caches are rebuilt lazily there
        state = self.__dict__.copy()
        state["_files"] = None
        state["_videos"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._files = _FileCache(self._cache_bytes)
        self._videos = ContainerCache(self._max_open_videos)

    def __repr__(self) -> str:
        return (f"LeRobotSource({str(self.root)!r}, version={self.version}, episodes={self.num_episodes}, "
                f"frames={self.num_frames}, fps={self.fps:g}, video_keys={self.video_keys})")


def _read_parquet_schema(path: Path) -> pa.Schema:
    if not path.is_file():
        raise FileNotFoundError(f"parquet file missing: {path}")
    try:
        return pq.read_schema(path)
    except (pa.ArrowException, OSError) as e:
        raise LeRobotFormatError(f"corrupt or unreadable parquet file {path}: {e}") from e


def _to_tensor(value, torch):
    a = np.asarray(value)
    if a.dtype.kind == "f":
        return torch.from_numpy(a.astype(np.float32))
    if a.dtype.kind in "iu":
        return torch.from_numpy(a.astype(np.int64))
    if a.dtype.kind == "b":
        return torch.from_numpy(a.copy())
    return value  # strings and other objects pass through, as in lerobot


def _decode_image_cell(cell, name: str, path: Path):
    """A parquet-stored image (HF `Image`: {bytes, path}) -> float32 (3, H, W) in [0, 1]."""
    import torch
    from PIL import Image

    data = cell.get("bytes") if isinstance(cell, dict) else None
    if not data:
        raise LeRobotFormatError(f"{path}: image column {name!r} holds no bytes")
    img = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
    return torch.from_numpy(img.copy()).permute(2, 0, 1).float().div_(255.0)


def open_dataset(root: str | os.PathLike, video_keys: Sequence[str] | str | None = None, *,
                 tolerance_s: float = 1e-4, **kwargs) -> LeRobotSource:
    """Open a local LeRobot dataset folder (v2.0, v2.1 or v3.0).

    `video_keys`: cameras `[i]` decodes (default all; GR00T short names from modality.json accepted; `[]` for
    none). `tolerance_s`: max |video frame time - requested time|, as lerobot's `tolerance_s`.
    Errors: a Hub id -> ValueError (no network is used); missing folder/file -> FileNotFoundError naming it;
    unsupported `codebase_version` or corrupt files -> LeRobotFormatError; unknown video key -> KeyError.
    """
    return LeRobotSource(root, video_keys, tolerance_s=tolerance_s, **kwargs)


def select_groups(vector, modality: Mapping, kind: str = "state") -> dict[str, Any]:
    """GR00T modality.json slicing: `vector (..., D)` (numpy or torch) -> {group: vector[..., start:end]}.

    e.g. GR1: {"left_arm": v[..., 0:7], "left_hand": v[..., 7:13], ...} in modality.json's order.
    """
    if modality is None or kind not in modality:
        raise KeyError(f"modality has no {kind!r} entry; available: {list(modality or {})}")
    groups = modality[kind]
    d = vector.shape[-1]
    out = {}
    for name, g in groups.items():
        if "start" not in g or "end" not in g:
            raise ValueError(f"modality[{kind!r}][{name!r}] lacks start/end: {g}")
        s, e = int(g["start"]), int(g["end"])
        if not 0 <= s < e <= d:
            raise ValueError(f"modality[{kind!r}][{name!r}] = [{s}:{e}] does not fit a vector of size {d}")
        out[name] = vector[..., s:e]
    return out


# ----------------------------------------------------------------------------------------------------------------
# Statistics (lerobot's layout: per feature min/max/mean/std/count and quantiles q01..q99)
# ----------------------------------------------------------------------------------------------------------------


def _image_sample_indices(n: int) -> np.ndarray:
    # As lerobot: every frame for short episodes, else ~n**0.75 evenly spaced frames (between 100 and 10000).
    if n <= 100:
        return np.arange(n)
    k = int(min(max(100, n**0.75), 10000))
    return np.round(np.linspace(0, n - 1, k)).astype(np.int64)


def compute_episode_stats(frames: Mapping[str, np.ndarray], features: Mapping[str, dict]) -> dict[str, dict]:
    """Per-feature statistics of one episode.

    frames: {feature: (T, ...) array}; video features as uint8 (T, H, W, 3). Numeric features reduce over time:
    min/max keep the feature's kind (ints stay ints), mean/std (population std) and quantiles are float64,
    count = [T]. Images: per channel over sampled frames and pixels, values in [0, 1], shape (3, 1, 1), as
    lerobot stores them. Quantiles are numpy's exact (linear) ones; lerobot's histogram estimates differ slightly.
    """
    out = {}
    for k, x in frames.items():
        dtype = features[k]["dtype"]
        x = np.asarray(x)
        if dtype in ("video", "image"):
            idx = _image_sample_indices(len(x))
            img = x[idx]
            stride = max(1, max(img.shape[1:3]) // 150) if max(img.shape[1:3]) > 300 else 1
            v = img[:, ::stride, ::stride].reshape(-1, 3).astype(np.float64) / 255.0  # (N*H*W, 3)
            s = {"min": v.min(0), "max": v.max(0), "mean": v.mean(0), "std": v.std(0)}
            s.update({q: np.quantile(v, p, axis=0) for q, p in QUANTILES.items()})
            s = {n: a.reshape(3, 1, 1) for n, a in s.items()}
            s["count"] = np.array([len(x)])
        else:
            v = x.reshape(len(x), -1)
            is_int = v.dtype.kind in "iub"
            vf = v.astype(np.float64)
            s = {"min": v.min(0).astype(np.int64) if is_int else vf.min(0),
                 "max": v.max(0).astype(np.int64) if is_int else vf.max(0),
                 "mean": vf.mean(0), "std": vf.std(0), "count": np.array([len(x)])}
            s.update({q: np.quantile(vf, p, axis=0) for q, p in QUANTILES.items()})
        out[k] = {n: s[n] for n in STAT_NAMES}
    return out


def aggregate_stats(per_episode: Sequence[Mapping[str, Mapping[str, np.ndarray]]]) -> dict[str, dict]:
    """Combine episode statistics as lerobot does: min of mins, max of maxes, count-weighted mean, pooled
    (population) variance, summed counts; quantiles are count-weighted means of the episode quantiles."""
    keys = list(dict.fromkeys(k for ep in per_episode for k in ep))
    out = {}
    for k in keys:
        eps = [ep[k] for ep in per_episode if k in ep]
        counts = np.array([float(np.asarray(e["count"]).reshape(-1)[0]) for e in eps])
        w = counts / counts.sum()
        shape = (-1,) + (1,) * (np.asarray(eps[0]["mean"]).ndim)
        wb = w.reshape(shape)
        means = np.stack([np.asarray(e["mean"], dtype=np.float64) for e in eps])
        mean = (wb * means).sum(0)
        var = (wb * (np.stack([np.asarray(e["std"], dtype=np.float64) for e in eps]) ** 2
                     + (means - mean) ** 2)).sum(0)
        s = {"min": np.min(np.stack([np.asarray(e["min"]) for e in eps]), 0),
             "max": np.max(np.stack([np.asarray(e["max"]) for e in eps]), 0),
             "mean": mean, "std": np.sqrt(var), "count": np.array([int(counts.sum())])}
        for q in QUANTILES:
            if all(q in e for e in eps):
                s[q] = (wb * np.stack([np.asarray(e[q], dtype=np.float64) for e in eps])).sum(0)
        out[k] = s
    return out


def _stats_to_json(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict:
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}


# ----------------------------------------------------------------------------------------------------------------
# Writer
# ----------------------------------------------------------------------------------------------------------------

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


def _hf_feature(feat: dict, version: str) -> dict:
    """The `datasets` feature descriptor lerobot stores in the parquet `huggingface` metadata."""
    value = {"dtype": feat["dtype"], "_type": "Value"}
    if list(feat.get("shape", [1])) == [1]:
        return value
    # datasets >= 4 (lerobot 0.4.x, v3.0) calls fixed-length lists "List"; datasets 2.x (v2.x era) "Sequence".
    return {"feature": value, "length": int(feat["shape"][0]), "_type": "List" if version == "v3.0" else "Sequence"}


def _tasks_table(tasks: Mapping[str, int]) -> pa.Table:
    """meta/tasks.parquet as lerobot 0.4.4 writes it: a pandas frame of `task_index`, indexed by the task string."""
    names = list(tasks)
    schema = pa.schema([("task_index", pa.int64()), ("__index_level_0__", pa.large_string())])
    pandas_md = {
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": None, "field_name": None, "pandas_type": "unicode", "numpy_type": "object",
                            "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64",
             "metadata": None},
            {"name": None, "field_name": "__index_level_0__", "pandas_type": "unicode", "numpy_type": "object",
             "metadata": None},
        ],
        "attributes": {},
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    schema = schema.with_metadata({b"pandas": json.dumps(pandas_md).encode()})
    return pa.table([pa.array([tasks[n] for n in names], pa.int64()), pa.array(names, pa.large_string())],
                    schema=schema)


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
        if version not in SUPPORTED_VERSIONS:
            raise ValueError(f"version {version!r} not supported; choose one of {SUPPORTED_VERSIONS}")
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
        self._episode_rows: list[dict] = []
        self._episode_stats: list[dict] = []
        self._num_frames = 0
        self._video_info: dict[str, dict] = {}
        self._finalized = False
        self._scratch = self.root / f".writer-tmp-{os.getpid()}"
        self._scratch.mkdir(parents=True, exist_ok=True)
        # v3.0 rolling state: the open data file and, per camera, the episodes waiting to be concatenated.
        self._data = {"chunk": 0, "file": 0, "writer": None, "sink": None, "tmp": None, "frames": 0}
        self._vid = {k: {"chunk": 0, "file": 0, "pending": [], "bytes": 0.0, "cursor": Fraction(0)}
                     for k in self.video_keys}
        from tqdm.auto import tqdm

        self._progress = tqdm(total=total_episodes, desc=f"writing {self.root.name}", unit="episode",
                              disable=(not show_progress) if show_progress is not None else None)

    @classmethod
    def create(cls, root, fps, features, robot_type=None, **kwargs) -> "LeRobotWriter":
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
        task: str | Sequence[str] = None,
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
        ep = len(self._episode_rows)
        lengths = {len(np.asarray(v)) for v in list(frames.values()) + list(videos.values())}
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
                "index": self._num_frames + fi, "task_index": task_idx}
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
        for k in self.video_keys:
            if k not in videos:
                raise ValueError(f"episode {ep}: video {k!r} missing (declared cameras: {self.video_keys})")
            v = np.asarray(videos[k])
            h, w, _ = self.features[k]["shape"]
            if v.dtype != np.uint8 or v.shape != (n, h, w, 3):
                raise ValueError(f"episode {ep}: video {k!r} must be uint8 ({n}, {h}, {w}, 3), got "
                                 f"{v.dtype} {v.shape}")
        extra = set(videos) - set(self.video_keys)
        if extra:
            raise ValueError(f"episode {ep}: undeclared cameras {sorted(extra)}")

        stats = compute_episode_stats({**{k: videos[k] for k in self.video_keys},
                                       **{k: cols[k] for k in self.data_keys}}, self.features)
        row = {"episode_index": ep, "tasks": ep_tasks, "length": n}
        table = self._arrow_table(cols)
        if self.version == "v3.0":
            row.update(self._write_data_v3(table, n))
            for k in self.video_keys:
                row.update(self._write_video_v3(k, videos[k], ep))
        else:
            chunk = ep // self.chunks_size
            path = self.root / _V2_DATA_PATH.format(episode_chunk=chunk, episode_index=ep)
            _atomic_write_parquet(path, table)
            for k in self.video_keys:
                out = self.root / _V2_VIDEO_PATH.format(episode_chunk=chunk, video_key=k, episode_index=ep)
                enc = encode_video(out, videos[k], self.fps, codec=self.video_codec, crf=self.crf, gop=self.gop)
                self._video_info.setdefault(k, enc.info())
        row["stats"] = stats
        self._episode_rows.append(row)
        self._num_frames += n
        self._progress.update(1)
        return ep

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
        hf = {"info": {"features": {k: _hf_feature(self.features[k], self.version) for k in self.data_keys}}}
        schema = pa.schema(fields, metadata={b"huggingface": json.dumps(hf).encode()})
        return pa.Table.from_arrays(arrays, schema=schema)

    def _next(self, state: dict) -> None:
        state["file"] += 1
        if state["file"] >= self.chunks_size:
            state["chunk"], state["file"] = state["chunk"] + 1, 0

    def _write_data_v3(self, table: pa.Table, n: int) -> dict:
        d = self._data
        if d["writer"] is not None:
            # lerobot's rule: the episode's size is estimated from the current file's bytes per frame.
            written = d["sink"].tell()
            if written + written / d["frames"] * n >= self.data_limit:
                self._close_data_v3()
                self._next(d)
        if d["writer"] is None:
            final = self.root / _V3_DATA_PATH.format(chunk_index=d["chunk"], file_index=d["file"])
            final.parent.mkdir(parents=True, exist_ok=True)
            d["final"], d["tmp"] = final, _tmp(final)
            d["sink"] = pa.OSFile(str(d["tmp"]), "wb")
            d["writer"] = pq.ParquetWriter(d["sink"], table.schema)
            d["frames"] = 0
        d["writer"].write_table(table)  # one row group per episode: an episode reads without its neighbours
        d["frames"] += n
        return {"data/chunk_index": d["chunk"], "data/file_index": d["file"],
                "dataset_from_index": self._num_frames, "dataset_to_index": self._num_frames + n}

    def _close_data_v3(self) -> None:
        d = self._data
        if d["writer"] is not None:
            d["writer"].close()
            d["sink"].close()
            os.replace(d["tmp"], d["final"])
            d["writer"] = None

    def _write_video_v3(self, key: str, frames: np.ndarray, ep: int) -> dict:
        v = self._vid[key]
        tmp = self._scratch / f"{key}-{ep:06d}.mp4"
        enc = encode_video(tmp, frames, self.fps, codec=self.video_codec, crf=self.crf, gop=self.gop)
        self._video_info.setdefault(key, enc.info())
        if v["pending"] and v["bytes"] + enc.size_bytes >= self.video_limit:
            self._flush_video_v3(key)
            self._next(v)
        start = v["cursor"]
        v["pending"].append((tmp, start))
        v["bytes"] += enc.size_bytes
        v["cursor"] = start + Fraction(len(frames)) / _fraction(self.fps)
        return {f"videos/{key}/chunk_index": v["chunk"], f"videos/{key}/file_index": v["file"],
                f"videos/{key}/from_timestamp": float(start), f"videos/{key}/to_timestamp": float(v["cursor"])}

    def _flush_video_v3(self, key: str) -> None:
        v = self._vid[key]
        if not v["pending"]:
            return
        out = self.root / _V3_VIDEO_PATH.format(video_key=key, chunk_index=v["chunk"], file_index=v["file"])
        concat_videos([p for p, _ in v["pending"]], out, starts_s=[s for _, s in v["pending"]])
        for p, _ in v["pending"]:
            p.unlink()
        v["pending"], v["bytes"], v["cursor"] = [], 0.0, Fraction(0)

    # -- finalize -----------------------------------------------------------------------------------------------

    def finalize(self) -> Path:
        """Flush open files and write the metadata (info.json last). Returns the dataset root."""
        if self._finalized:
            return self.root
        if not self._episode_rows:
            raise ValueError(f"{self.root}: no episodes were added")
        self._progress.close()
        meta = self.root / "meta"
        feats = self._features_for_info()
        stats = aggregate_stats([r["stats"] for r in self._episode_rows])
        if self.version == "v3.0":
            self._close_data_v3()
            for k in self.video_keys:
                self._flush_video_v3(k)
            self._write_episodes_v3()
            _atomic_write_parquet(meta / "tasks.parquet", _tasks_table(self.tasks))
            _atomic_write_json(meta / "stats.json", _stats_to_json(stats))
            info = {
                "codebase_version": "v3.0",
                "robot_type": self.robot_type,
                "total_episodes": len(self._episode_rows),
                "total_frames": self._num_frames,
                "total_tasks": len(self.tasks),
                "chunks_size": self.chunks_size,
                "data_files_size_in_mb": self.data_files_size_in_mb,
                "video_files_size_in_mb": self.video_files_size_in_mb,
                "fps": self.fps,
                "splits": {"train": f"0:{len(self._episode_rows)}"},
                "data_path": _V3_DATA_PATH,
                "video_path": _V3_VIDEO_PATH if self.video_keys else None,
                "features": feats,
            }
        else:
            n_ep = len(self._episode_rows)
            _atomic_write_jsonl(meta / "episodes.jsonl",
                                ({"episode_index": r["episode_index"], "tasks": r["tasks"], "length": r["length"]}
                                 for r in self._episode_rows))
            _atomic_write_jsonl(meta / "tasks.jsonl", ({"task_index": i, "task": t} for t, i in self.tasks.items()))
            if self.version == "v2.0":
                _atomic_write_json(meta / "stats.json", _stats_to_json(stats))
            else:
                _atomic_write_jsonl(meta / "episodes_stats.jsonl",
                                    ({"episode_index": r["episode_index"], "stats": _stats_to_json(r["stats"])}
                                     for r in self._episode_rows))
            info = {
                "codebase_version": self.version,
                "robot_type": self.robot_type,
                "total_episodes": n_ep,
                "total_frames": self._num_frames,
                "total_tasks": len(self.tasks),
                "total_videos": n_ep * len(self.video_keys),
                "total_chunks": (n_ep - 1) // self.chunks_size + 1,
                "chunks_size": self.chunks_size,
                "fps": self.fps,
                "splits": {"train": f"0:{n_ep}"},
                "data_path": _V2_DATA_PATH,
                "video_path": _V2_VIDEO_PATH if self.video_keys else None,
                "features": feats,
            }
        if self.modality is not None:
            _atomic_write_json(meta / "modality.json", self.modality)
        shutil.rmtree(self._scratch, ignore_errors=True)
        _atomic_write_json(meta / "info.json", info)  # last: its presence marks a complete dataset
        self._finalized = True
        return self.root

    def abort(self) -> None:
        """Stop without writing metadata; temporary files are removed (the folder is not a valid dataset)."""
        self._progress.close()
        d = self._data
        if d["writer"] is not None:
            d["writer"].close()
            d["sink"].close()
            Path(d["tmp"]).unlink(missing_ok=True)
            d["writer"] = None
        shutil.rmtree(self._scratch, ignore_errors=True)
        self._finalized = True

    def _features_for_info(self) -> dict:
        out = {}
        for k, f in self.features.items():
            f = dict(f)
            if f["dtype"] == "video":
                f.setdefault("names", ["height", "width", "channel"])
                info = dict(self._video_info.get(k, {}))
                if self.version == "v2.0":  # v2.0 (GR00T) calls it video_info and omits size/channel keys
                    f["video_info"] = {x: info[x] for x in ("video.fps", "video.codec", "video.pix_fmt",
                                                            "video.is_depth_map", "has_audio") if x in info}
                else:
                    f["info"] = info
            else:
                f.setdefault("names", None)
            out[k] = f
        return out

    def _write_episodes_v3(self) -> None:
        """meta/episodes/chunk-*/file-*.parquet, column for column as lerobot 0.4.4 writes it. Rows are written in
        batches of `metadata_buffer_size`; a batch starts a new file once the current one reaches the data size."""
        rows = [self._episode_meta_row(r) for r in self._episode_rows]
        schema = self._episode_schema()
        chunk, file, current, cur_bytes = 0, 0, [], 0
        files: list[tuple[int, int, list[dict]]] = []
        for b in range(0, len(rows), self.metadata_buffer_size):
            batch = rows[b:b + self.metadata_buffer_size]
            if current and cur_bytes >= self.data_limit:
                files.append((chunk, file, current))
                file += 1
                if file >= self.chunks_size:
                    chunk, file = chunk + 1, 0
                current = []
            current += batch
            buf = pa.BufferOutputStream()
            pq.write_table(pa.Table.from_pylist(self._with_meta_index(current, chunk, file), schema=schema), buf)
            cur_bytes = buf.getvalue().size
        files.append((chunk, file, current))
        for c, f, rs in files:
            table = pa.Table.from_pylist(self._with_meta_index(rs, c, f), schema=schema)
            _atomic_write_parquet(self.root / _V3_EPISODES_PATH.format(chunk_index=c, file_index=f), table)

    @staticmethod
    def _with_meta_index(rows, chunk, file):
        return [{**r, "meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file} for r in rows]

    def _episode_meta_row(self, r: dict) -> dict:
        row = {k: v for k, v in r.items() if k != "stats"}
        for k, st in r["stats"].items():
            for s in STAT_NAMES:
                row[f"stats/{k}/{s}"] = np.asarray(st[s]).tolist()
        return row

    def _episode_schema(self) -> pa.Schema:
        f = [("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
             ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
             ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64())]
        for k in self.video_keys:
            f += [(f"videos/{k}/chunk_index", pa.int64()), (f"videos/{k}/file_index", pa.int64()),
                  (f"videos/{k}/from_timestamp", pa.float64()), (f"videos/{k}/to_timestamp", pa.float64())]
        d3 = pa.list_(pa.list_(pa.list_(pa.float64())))
        for k, feat in self.features.items():
            is_int = np.dtype(feat["dtype"]).kind in "iub" if feat["dtype"] != "video" else False
            for s in STAT_NAMES:
                if s == "count":
                    t = pa.list_(pa.int64())
                elif feat["dtype"] == "video":
                    t = d3
                elif s in ("min", "max") and is_int:
                    t = pa.list_(pa.int64())
                else:
                    t = pa.list_(pa.float64())
                f.append((f"stats/{k}/{s}", t))
        f += [("meta/episodes/chunk_index", pa.int64()), ("meta/episodes/file_index", pa.int64())]
        return pa.schema(f)


def _fraction(x: float) -> Fraction:
    return Fraction(x).limit_denominator(1001)
