"""Read a local LeRobot dataset (v2.0, v2.1, v3.0) as `lerobot.LeRobotDataset` reads it: `open_dataset(root)` ->
`LeRobotSource`, whose `[i]` returns what `lerobot.LeRobotDataset[i]` returns, plus `get_frames` /
`get_video_frames` for the few frames per episode a training sample needs. Where the files are is the layout's
business (`layouts.layout_for(version)`)."""

from __future__ import annotations

import io
import logging
import os
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gala_exp.lerobot.fileio import read_jsonl, read_parquet, table_to_numpy
from gala_exp.lerobot.format import (
    DEFAULT_CHUNKS_SIZE,
    INFO_PATH,
    EpisodeInfo,
    LeRobotFormatError,
    check_version,
    read_json,
    resolve_root,
)
from gala_exp.lerobot.layouts import layout_for
from gala_exp.lerobot.stats import aggregate_stats
from gala_exp.lerobot.video import ContainerCache, decode_frames

log = logging.getLogger(__name__)

__all__ = ["LeRobotSource", "open_dataset", "select_groups"]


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
        self.root = resolve_root(root)
        self.info, self.version = check_version(self.root)  # first: nothing else is read before this
        self.tolerance_s = float(tolerance_s)
        missing = [k for k in ("features", "fps") if k not in self.info]
        if missing:
            raise LeRobotFormatError(f"{self.root / INFO_PATH}: missing keys {missing}")
        self.features: dict[str, dict] = self.info["features"]
        self.fps = float(self.info["fps"])
        self.chunks_size = int(self.info.get("chunks_size", DEFAULT_CHUNKS_SIZE))
        modality_path = self.root / "meta" / "modality.json"
        self.modality: dict | None = read_json(modality_path) if modality_path.is_file() else None
        self.all_video_keys = [k for k, f in self.features.items() if f.get("dtype") == "video"]
        self.video_keys = self._resolve_video_keys(video_keys)
        self.layout = layout_for(self.version)
        self.tasks = self.layout.read_tasks(self.root)
        self.episodes = self.layout.read_episodes(self.root, self.info, self.all_video_keys, self.chunks_size,
                                                  self.fps)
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
                raw = read_json(path)
                self._stats = {k: {s: np.asarray(v) for s, v in d.items()} for k, d in raw.items()}
            elif (self.root / "meta" / "episodes_stats.jsonl").is_file():
                rows = read_jsonl(self.root / "meta" / "episodes_stats.jsonl")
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
            cols = table_to_numpy(read_parquet(ep.data_path), ep.data_path)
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
