"""Where each LeRobot version keeps its files: one object per layout answers what the reader and the writer ask
(`layout_for(version)`), so neither branches on the version.

::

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

A layout answers: the task table (`read_tasks`), the episode table with each episode's data and video files
(`read_episodes`), how the parquet `huggingface` metadata names fixed-length lists (`hf_list_type`), how info.json
describes a camera's encoding (`video_info_entry`), where an episode's files go as it is written (`open_sink`: per
episode in v2.x, rolling shared files in v3.0) and which metadata files a finished dataset has (`write_metadata`).
"""

from __future__ import annotations

import abc
import dataclasses
import json
import os
import shutil
from collections.abc import Mapping
from fractions import Fraction
from pathlib import Path
from typing import Protocol

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gala_exp.lerobot.fileio import (
    atomic_write_json,
    atomic_write_jsonl,
    atomic_write_parquet,
    read_jsonl,
    read_parquet,
    read_parquet_schema,
    tmp_path,
)
from gala_exp.lerobot.format import SUPPORTED_VERSIONS, EpisodeInfo, LeRobotFormatError, VideoSpan
from gala_exp.lerobot.stats import STAT_NAMES, stats_to_json
from gala_exp.lerobot.video import concat_videos, encode_video



class WriterState(Protocol):
    """What a layout reads of the writer it serves (`LeRobotWriter` is the one implementation): a protocol, so the
    layouts need not import the writer that imports them."""

    root: Path
    fps: float
    robot_type: str | None
    features: dict[str, dict]
    video_keys: list[str]
    tasks: dict[str, int]
    episode_rows: list[dict]             # one row per finished episode, in order
    num_frames: int                      # frames written so far
    video_info: dict[str, dict]          # per camera: the info.json `info` of its first episode
    scratch: Path                        # the writer's temporary folder inside root
    chunks_size: int
    data_files_size_in_mb: float
    video_files_size_in_mb: float
    data_limit: float                    # bytes per data file (v3.0 rolling files)
    video_limit: float                   # bytes per video file (v3.0 rolling files)
    metadata_buffer_size: int
    video_codec: str
    crf: int | None
    gop: int

__all__ = ["EpisodeSink", "Layout", "V2Layout", "V3Layout", "layout_for"]

_V2_DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
_V2_VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
_V3_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
_V3_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
_V3_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"


class EpisodeSink(abc.ABC):
    """Where a writer's episodes go, file by file, while it runs."""

    @abc.abstractmethod
    def write_episode(self, ep: int, table: pa.Table, videos: Mapping[str, np.ndarray]) -> dict:
        """Store one episode's data table (T rows) and camera frames {key: uint8 (T, H, W, 3)}; returns the
        episode-table fields that say where they went (none in v2.x, where the paths follow from the index)."""

    def close(self) -> None:
        """Flush and rename whatever is still open (before the metadata is written)."""

    def abort(self) -> None:
        """Drop whatever is still open, leaving no temporary file behind."""


class Layout(abc.ABC):
    """One on-disk layout of a LeRobot version (see the module docstring)."""

    version: str
    data_path: str  # info.json's data_path template
    video_path: str  # ... video_path template
    hf_list_type: str  # the `datasets` feature type of fixed-length lists in the parquet metadata

    # -- reading ------------------------------------------------------------------------------------------------
    @abc.abstractmethod
    def read_tasks(self, root: Path) -> dict[int, str]:
        """The task table -> {task_index: task string}."""

    @abc.abstractmethod
    def read_episodes(self, root: Path, info: dict, video_keys: list[str], chunks_size: int,
                      fps: float) -> tuple[EpisodeInfo, ...]:
        """The episode table, sorted by episode_index, with each episode's data file and camera spans."""

    # -- writing ------------------------------------------------------------------------------------------------
    def video_info_entry(self, info: dict) -> tuple[str, dict]:
        """How info.json's feature of a camera records its encoding `info`: (key, value)."""
        return "info", info

    @abc.abstractmethod
    def open_sink(self, writer: WriterState) -> EpisodeSink:
        """The sink `writer`'s episodes are written through."""

    @abc.abstractmethod
    def write_metadata(self, writer: WriterState, stats: dict, features: dict) -> dict:
        """Write the episode table, the task table and the statistics of a finished `writer`; returns the content
        of meta/info.json (written last, by the writer). `features`: info.json's features."""


# ---------------------------------------------------------------------------------------------------------------- v2


class V2Layout(Layout):
    """v2.0 / v2.1: one parquet and one mp4 per episode, JSON-lines metadata. v2.0 (GR00T) keeps the dataset's
    statistics in stats.json, v2.1 per episode in episodes_stats.jsonl."""

    data_path = _V2_DATA_PATH
    video_path = _V2_VIDEO_PATH
    hf_list_type = "Sequence"  # datasets 2.x, the v2.x era

    def __init__(self, version: str):
        if version not in ("v2.0", "v2.1"):
            raise ValueError(f"V2Layout is for v2.0 / v2.1, got {version!r}")
        self.version = version

    def read_tasks(self, root: Path) -> dict[int, str]:
        path = root / "meta" / "tasks.jsonl"
        if not path.is_file():
            raise FileNotFoundError(f"task table missing: {path}")
        return {int(r["task_index"]): r["task"] for r in read_jsonl(path)}

    def read_episodes(self, root, info, video_keys, chunks_size, fps):
        path = root / "meta" / "episodes.jsonl"
        if not path.is_file():
            raise FileNotFoundError(f"episode table missing: {path}")
        rows = sorted(read_jsonl(path), key=lambda r: int(r["episode_index"]))
        data_tpl = info.get("data_path", self.data_path)
        video_tpl = info.get("video_path", self.video_path)
        out, start = [], 0
        for r in rows:
            ep, n = int(r["episode_index"]), int(r["length"])
            chunk = ep // chunks_size
            videos = {
                k: VideoSpan(root / video_tpl.format(episode_chunk=chunk, video_key=k, episode_index=ep), 0.0, n / fps)
                for k in video_keys
            }
            data = root / data_tpl.format(episode_chunk=chunk, episode_index=ep)
            out.append(EpisodeInfo(ep, n, start, start + n, tuple(r.get("tasks", ())), data, 0, videos))
            start += n
        return tuple(out)

    def video_info_entry(self, info):
        if self.version == "v2.0":  # v2.0 (GR00T) calls it video_info and omits size/channel keys
            return "video_info", {x: info[x] for x in ("video.fps", "video.codec", "video.pix_fmt",
                                                       "video.is_depth_map", "has_audio") if x in info}
        return "info", info

    def open_sink(self, writer):
        return _V2Sink(writer, self)

    def write_metadata(self, writer, stats, features):
        meta = writer.root / "meta"
        rows = writer.episode_rows
        n_ep = len(rows)
        atomic_write_jsonl(meta / "episodes.jsonl",
                           ({"episode_index": r["episode_index"], "tasks": r["tasks"], "length": r["length"]}
                            for r in rows))
        atomic_write_jsonl(meta / "tasks.jsonl", ({"task_index": i, "task": t} for t, i in writer.tasks.items()))
        if self.version == "v2.0":
            atomic_write_json(meta / "stats.json", stats_to_json(stats))
        else:
            atomic_write_jsonl(meta / "episodes_stats.jsonl",
                               ({"episode_index": r["episode_index"], "stats": stats_to_json(r["stats"])}
                                for r in rows))
        return {
            "codebase_version": self.version,
            "robot_type": writer.robot_type,
            "total_episodes": n_ep,
            "total_frames": writer.num_frames,
            "total_tasks": len(writer.tasks),
            "total_videos": n_ep * len(writer.video_keys),
            "total_chunks": (n_ep - 1) // writer.chunks_size + 1,
            "chunks_size": writer.chunks_size,
            "fps": writer.fps,
            "splits": {"train": f"0:{n_ep}"},
            "data_path": self.data_path,
            "video_path": self.video_path if writer.video_keys else None,
            "features": features,
        }


class _V2Sink(EpisodeSink):
    """Each episode in its own parquet and mp4 files, named by its index."""

    def __init__(self, writer: WriterState, layout: V2Layout):
        self.w, self.layout = writer, layout

    def write_episode(self, ep, table, videos):
        w = self.w
        chunk = ep // w.chunks_size
        atomic_write_parquet(w.root / self.layout.data_path.format(episode_chunk=chunk, episode_index=ep), table)
        for k in w.video_keys:
            out = w.root / self.layout.video_path.format(episode_chunk=chunk, video_key=k, episode_index=ep)
            enc = _episode_video(videos[k], out, w)
            w.video_info.setdefault(k, enc.info())
        return {}


# ---------------------------------------------------------------------------------------------------------------- v3


class V3Layout(Layout):
    """v3.0: episodes share data and video files that roll over by size; the episode table is parquet."""

    version = "v3.0"
    data_path = _V3_DATA_PATH
    video_path = _V3_VIDEO_PATH
    hf_list_type = "List"  # datasets >= 4 (lerobot 0.4.x)

    def read_tasks(self, root: Path) -> dict[int, str]:
        path = root / "meta" / "tasks.parquet"
        table = read_parquet(path)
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

    def read_episodes(self, root, info, video_keys, chunks_size, fps):
        files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
        if not files:
            raise FileNotFoundError(f"episode table missing: no parquet files under {root / 'meta/episodes'}")
        wanted = ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                  "dataset_to_index"]
        for k in video_keys:
            wanted += [f"videos/{k}/{c}" for c in ("chunk_index", "file_index", "from_timestamp", "to_timestamp")]
        rows: list[dict] = []
        for f in files:
            schema = read_parquet_schema(f)
            missing = [c for c in wanted if c not in schema.names]
            if missing:
                raise LeRobotFormatError(f"{f}: episode table lacks columns {missing}")
            rows += read_parquet(f, columns=wanted).to_pylist()
        rows.sort(key=lambda r: r["episode_index"])
        data_tpl = info.get("data_path", self.data_path)
        video_tpl = info.get("video_path", self.video_path)
        # Row of each episode inside its data file: episodes of one file are stored back to back in index order.
        file_first: dict[Path, int] = {}
        for r in rows:
            p = root / data_tpl.format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
            file_first[p] = min(file_first.get(p, r["dataset_from_index"]), r["dataset_from_index"])
        out = []
        for r in rows:
            p = root / data_tpl.format(chunk_index=r["data/chunk_index"], file_index=r["data/file_index"])
            videos = {}
            for k in video_keys:
                c, fi = r[f"videos/{k}/chunk_index"], r[f"videos/{k}/file_index"]
                videos[k] = VideoSpan(root / video_tpl.format(video_key=k, chunk_index=c, file_index=fi),
                                      float(r[f"videos/{k}/from_timestamp"]), float(r[f"videos/{k}/to_timestamp"]))
            a, b = int(r["dataset_from_index"]), int(r["dataset_to_index"])
            if b - a != int(r["length"]):
                raise LeRobotFormatError(f"{root / 'meta/episodes'}: episode {r['episode_index']} has length "
                                         f"{r['length']} but dataset_to_index - dataset_from_index = {b - a}")
            out.append(EpisodeInfo(int(r["episode_index"]), int(r["length"]), a, b, tuple(r["tasks"]), p,
                                   a - file_first[p], videos))
        return tuple(out)

    def open_sink(self, writer):
        return _V3Sink(writer, self)

    def write_metadata(self, writer, stats, features):
        meta = writer.root / "meta"
        self._write_episodes(writer)
        atomic_write_parquet(meta / "tasks.parquet", _tasks_table(writer.tasks))
        atomic_write_json(meta / "stats.json", stats_to_json(stats))
        n_ep = len(writer.episode_rows)
        return {
            "codebase_version": self.version,
            "robot_type": writer.robot_type,
            "total_episodes": n_ep,
            "total_frames": writer.num_frames,
            "total_tasks": len(writer.tasks),
            "chunks_size": writer.chunks_size,
            "data_files_size_in_mb": writer.data_files_size_in_mb,
            "video_files_size_in_mb": writer.video_files_size_in_mb,
            "fps": writer.fps,
            "splits": {"train": f"0:{n_ep}"},
            "data_path": self.data_path,
            "video_path": self.video_path if writer.video_keys else None,
            "features": features,
        }

    def _write_episodes(self, w: WriterState) -> None:
        """meta/episodes/chunk-*/file-*.parquet, column for column as lerobot 0.4.4 writes it. Rows are written in
        batches of `metadata_buffer_size`; a batch starts a new file once the current one reaches the data size."""
        rows = [_episode_meta_row(r) for r in w.episode_rows]
        schema = _episode_schema(w)
        chunk, file, current, cur_bytes = 0, 0, [], 0
        files: list[tuple[int, int, list[dict]]] = []
        for b in range(0, len(rows), w.metadata_buffer_size):
            batch = rows[b:b + w.metadata_buffer_size]
            if current and cur_bytes >= w.data_limit:
                files.append((chunk, file, current))
                file += 1
                if file >= w.chunks_size:
                    chunk, file = chunk + 1, 0
                current = []
            current += batch
            buf = pa.BufferOutputStream()
            pq.write_table(pa.Table.from_pylist(_with_meta_index(current, chunk, file), schema=schema), buf)
            cur_bytes = buf.getvalue().size
        files.append((chunk, file, current))
        for c, f, rs in files:
            table = pa.Table.from_pylist(_with_meta_index(rs, c, f), schema=schema)
            atomic_write_parquet(w.root / _V3_EPISODES_PATH.format(chunk_index=c, file_index=f), table)


class _V3Sink(EpisodeSink):
    """The open data file and, per camera, the episodes waiting to be concatenated into the current mp4."""

    def __init__(self, writer: WriterState, layout: V3Layout):
        self.w, self.layout = writer, layout
        self._data = {"chunk": 0, "file": 0, "writer": None, "sink": None, "tmp": None, "frames": 0}
        self._vid = {k: {"chunk": 0, "file": 0, "pending": [], "bytes": 0.0, "cursor": Fraction(0)}
                     for k in writer.video_keys}

    def write_episode(self, ep, table, videos):
        row = self._write_data(table, table.num_rows)
        for k in self.w.video_keys:
            row.update(self._write_video(k, videos[k], ep))
        return row

    def close(self) -> None:
        self._close_data()
        for k in self.w.video_keys:
            self._flush_video(k)

    def abort(self) -> None:
        d = self._data
        if d["writer"] is not None:
            d["writer"].close()
            d["sink"].close()
            Path(d["tmp"]).unlink(missing_ok=True)
            d["writer"] = None

    def _next(self, state: dict) -> None:
        state["file"] += 1
        if state["file"] >= self.w.chunks_size:
            state["chunk"], state["file"] = state["chunk"] + 1, 0

    def _write_data(self, table: pa.Table, n: int) -> dict:
        d, w = self._data, self.w
        if d["writer"] is not None:
            # lerobot's rule: the episode's size is estimated from the current file's bytes per frame.
            written = d["sink"].tell()
            if written + written / d["frames"] * n >= w.data_limit:
                self._close_data()
                self._next(d)
        if d["writer"] is None:
            final = w.root / self.layout.data_path.format(chunk_index=d["chunk"], file_index=d["file"])
            final.parent.mkdir(parents=True, exist_ok=True)
            d["final"], d["tmp"] = final, tmp_path(final)
            d["sink"] = pa.OSFile(str(d["tmp"]), "wb")
            d["writer"] = pq.ParquetWriter(d["sink"], table.schema)
            d["frames"] = 0
        d["writer"].write_table(table)  # one row group per episode: an episode reads without its neighbours
        d["frames"] += n
        return {"data/chunk_index": d["chunk"], "data/file_index": d["file"],
                "dataset_from_index": w.num_frames, "dataset_to_index": w.num_frames + n}

    def _close_data(self) -> None:
        d = self._data
        if d["writer"] is not None:
            d["writer"].close()
            d["sink"].close()
            os.replace(d["tmp"], d["final"])
            d["writer"] = None

    def _write_video(self, key: str, frames: np.ndarray, ep: int) -> dict:
        v, w = self._vid[key], self.w
        tmp = w.scratch / f"{key}-{ep:06d}.mp4"
        enc = _episode_video(frames, tmp, w)
        w.video_info.setdefault(key, enc.info())
        if v["pending"] and v["bytes"] + enc.size_bytes >= w.video_limit:
            self._flush_video(key)
            self._next(v)
        start = v["cursor"]
        v["pending"].append((tmp, start))
        v["bytes"] += enc.size_bytes
        v["cursor"] = start + Fraction(enc.num_frames) / _fraction(w.fps)
        return {f"videos/{key}/chunk_index": v["chunk"], f"videos/{key}/file_index": v["file"],
                f"videos/{key}/from_timestamp": float(start), f"videos/{key}/to_timestamp": float(v["cursor"])}

    def _flush_video(self, key: str) -> None:
        v = self._vid[key]
        if not v["pending"]:
            return
        out = self.w.root / self.layout.video_path.format(video_key=key, chunk_index=v["chunk"], file_index=v["file"])
        concat_videos([p for p, _ in v["pending"]], out, starts_s=[s for _, s in v["pending"]])
        for p, _ in v["pending"]:
            p.unlink()
        v["pending"], v["bytes"], v["cursor"] = [], 0.0, Fraction(0)


def _episode_video(frames, out: Path, w: WriterState):
    """Encode an episode's frames to `out`, or copy a pre-encoded episode there (writer.EncodedEpisodeVideo: it has
    a ``video`` and was checked against the writer by add_episode)."""
    if not hasattr(frames, "video"):
        return encode_video(out, frames, w.fps, codec=w.video_codec, crf=w.crf, gop=w.gop)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_path(out)
    shutil.copyfile(frames.video.path, tmp)
    os.replace(tmp, out)
    return dataclasses.replace(frames.video, path=out)


def _fraction(x: float) -> Fraction:
    return Fraction(x).limit_denominator(1001)


def _with_meta_index(rows, chunk, file):
    return [{**r, "meta/episodes/chunk_index": chunk, "meta/episodes/file_index": file} for r in rows]


def _episode_meta_row(r: dict) -> dict:
    row = {k: v for k, v in r.items() if k != "stats"}
    for k, st in r["stats"].items():
        for s in STAT_NAMES:
            row[f"stats/{k}/{s}"] = np.asarray(st[s]).tolist()
    return row


def _episode_schema(w: WriterState) -> pa.Schema:
    f = [("episode_index", pa.int64()), ("tasks", pa.list_(pa.string())), ("length", pa.int64()),
         ("data/chunk_index", pa.int64()), ("data/file_index", pa.int64()),
         ("dataset_from_index", pa.int64()), ("dataset_to_index", pa.int64())]
    for k in w.video_keys:
        f += [(f"videos/{k}/chunk_index", pa.int64()), (f"videos/{k}/file_index", pa.int64()),
              (f"videos/{k}/from_timestamp", pa.float64()), (f"videos/{k}/to_timestamp", pa.float64())]
    d3 = pa.list_(pa.list_(pa.list_(pa.float64())))
    for k, feat in w.features.items():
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


_LAYOUTS: dict[str, Layout] = {"v2.0": V2Layout("v2.0"), "v2.1": V2Layout("v2.1"), "v3.0": V3Layout()}


def layout_for(version: str) -> Layout:
    """The layout of a supported codebase_version (stateless: one shared instance per version)."""
    if version not in SUPPORTED_VERSIONS:
        raise ValueError(f"version {version!r} not supported; choose one of {SUPPORTED_VERSIONS}")
    return _LAYOUTS[version]
