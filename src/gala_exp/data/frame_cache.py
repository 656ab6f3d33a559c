"""An optional on-disk cache of decoded, resized camera frames: one uint8 memmap per (source, camera).

Decoding two video frames and resizing them is most of what a DataLoader worker does per sample (measured on the
mini corpus: ~70% of `PairSource.sample`); on a 2-core machine that work competes with the training step. With
``data.frame_cache=true`` every frame of every configured camera is decoded and resized once, at `setup()` in the main
process, into::

    <cache_dir>/<source>-<key>/
        index.json              key, its inputs, image size, per-episode frame offsets, frame counts per camera
        <camera>.npy            (num_frames, 3, H, W) uint8, episodes back to back (offsets in index.json)

and workers read the two frames of a pair from the memmap. The frames are the decode path's own, bit for bit: the
cache is filled with `LeRobotSource.get_video_frames` over every frame of an episode and `sources.resize_frames`
(which rounds to uint8), so a batch is the same with and without the cache (tests/data/test_frame_cache.py).

*Scale*: the cache holds every frame at the training size — the mini corpus at 96x96 is ~0.3 GB, Table VIII's 50.6M
frames would be terabytes — so it is an option for small corpora on CPU (on in `data=mini`), off by default.

Key: a hash of the cache format, the dataset root, the video key, the image size, `meta/info.json` and the size and
modification time of every video and data file of the episodes (their timestamps choose the frames). A changed key
is a different folder; folders of the same source with another key are removed when the new one is built. Building
writes into a temporary folder beside the final one and renames it when complete, so a crash mid-build leaves no
folder under a name that is ever read (the temporary one is cleaned up on the next build).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import shutil
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from gala_exp.lerobot import LeRobotSource

log = logging.getLogger(__name__)

__all__ = ["FORMAT_VERSION", "FrameCache", "cache_key"]

#: Bump when the layout or the way frames are made changes: every existing cache is then rebuilt.
FORMAT_VERSION = 1
_INDEX = "index.json"


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text)


def cache_key(reader: LeRobotSource, video_keys: list[str], image_size: tuple[int, int]) -> tuple[str, dict]:
    """-> (hex key, the inputs it hashes). Inputs: format version, root, cameras, image size, info.json, and
    (path, size, mtime) of every file the episodes' frames come from."""
    files = set()
    for ep in reader.episodes:
        files.add(Path(ep.data_path))
        for k in video_keys:
            files.add(Path(ep.videos[k].path))
    stats = []
    for f in sorted(files):
        st = f.stat()
        stats.append([str(f.relative_to(reader.root)) if f.is_relative_to(reader.root) else str(f), st.st_size,
                      st.st_mtime_ns])
    inputs = {"format": FORMAT_VERSION, "root": str(Path(reader.root).resolve()), "cameras": list(video_keys),
              "image_size": [int(x) for x in image_size],
              "info_sha": hashlib.sha256((Path(reader.root) / "meta" / "info.json").read_bytes()).hexdigest(),
              "files": stats}
    digest = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]
    return digest, inputs


class FrameCache:
    """Decoded, resized frames of one source's cameras (module docstring).

    Args:
        folder: the complete cache folder (holding index.json).

    `frames(episode, frame_indices, video_key) -> (T, 3, H, W) uint8`, what
    ``resize_frames(reader.get_video_frames(episode, frame_indices, video_key), (H, W))`` returns. Memmaps are
    opened lazily in each process (workers get the folder, not open files).
    """

    def __init__(self, folder: str | os.PathLike) -> None:
        self.folder = Path(folder)
        index = json.loads((self.folder / _INDEX).read_text())
        self.key = index["key"]
        self.image_size = tuple(index["image_size"])
        self.offsets = {int(e): (int(o), int(n)) for e, (o, n) in index["episodes"].items()}
        self.files = dict(index["files"])  # video key -> file name
        self.num_frames = int(index["num_frames"])
        self._arrays: dict[str, np.ndarray] = {}

    # ------------------------------------------------------------------------------------------------ reading
    def _array(self, video_key: str) -> np.ndarray:
        arr = self._arrays.get(video_key)
        if arr is None:
            arr = np.load(self.folder / self.files[video_key], mmap_mode="r")
            self._arrays[video_key] = arr
        return arr

    def frames(self, episode: int, frame_indices, video_key: str) -> np.ndarray:
        start, length = self.offsets[int(episode)]
        fi = np.asarray(frame_indices, dtype=np.int64).reshape(-1)
        if fi.size and (fi.min() < 0 or fi.max() >= length):
            raise IndexError(f"frame indices {fi.min()}..{fi.max()} outside episode {episode} (length {length}) "
                             f"of frame cache {self.folder}")
        return np.ascontiguousarray(self._array(video_key)[start + fi])

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_arrays"] = {}
        return state

    # ------------------------------------------------------------------------------------------------ opening
    @classmethod
    def open(cls, cache_dir: str | os.PathLike, name: str, reader: LeRobotSource, video_keys: list[str],
             image_size: tuple[int, int], *, progress: bool = True) -> FrameCache:
        """The cache of source `name` under `cache_dir`, built first when absent or when its key changed."""
        key, inputs = cache_key(reader, list(video_keys), tuple(image_size))
        cache_dir = Path(cache_dir)
        folder = cache_dir / f"{_slug(name)}-{key}"
        if cls._complete(folder, key, video_keys):
            return cls(folder)
        cls._build(folder, key, inputs, reader, list(video_keys), tuple(image_size), name, progress)
        for old in cache_dir.glob(f"{_slug(name)}-*"):  # other keys of this source, and crashed builds' leftovers
            if old != folder and re.fullmatch(rf"{re.escape(_slug(name))}-[0-9a-f]{{16}}", old.name):
                shutil.rmtree(old, ignore_errors=True)
        for tmp in cache_dir.glob(f".{_slug(name)}-*.tmp-*"):
            pid = tmp.name.rsplit("-", 1)[-1]
            if not pid.isdigit() or not _alive(int(pid)):
                shutil.rmtree(tmp, ignore_errors=True)
        return cls(folder)

    @staticmethod
    def _complete(folder: Path, key: str, video_keys) -> bool:
        try:
            index = json.loads((folder / _INDEX).read_text())
        except (OSError, ValueError):
            return False
        if index.get("key") != key or sorted(index.get("files", {})) != sorted(video_keys):
            return False
        H, W = index["image_size"]
        want = int(index["num_frames"]) * 3 * H * W
        for f in index["files"].values():
            try:
                arr = np.load(folder / f, mmap_mode="r")
            except (OSError, ValueError):
                return False
            if arr.dtype != np.uint8 or arr.size != want:
                return False
        return True

    @classmethod
    def _build(cls, folder: Path, key: str, inputs: dict, reader: LeRobotSource, video_keys: list[str],
               image_size: tuple[int, int], name: str, progress: bool) -> None:
        from gala_exp.data.sources import resize_frames

        folder.parent.mkdir(parents=True, exist_ok=True)
        tmp = folder.parent / f".{folder.name}.tmp-{os.getpid()}"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        H, W = image_size
        episodes, offset = {}, 0
        for ep in reader.episodes:
            episodes[str(ep.episode_index)] = [offset, int(ep.length)]
            offset += int(ep.length)
        files = {k: f"{_slug(k)}.npy" for k in video_keys}
        t0 = time.perf_counter()
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=offset * len(video_keys), desc=f"frame cache {name}", unit="frame", leave=False)
        try:
            for k in video_keys:
                arr = np.lib.format.open_memmap(tmp / files[k], mode="w+", dtype=np.uint8, shape=(offset, 3, H, W))
                for ep in reader.episodes:
                    start, n = episodes[str(ep.episode_index)]
                    # the decode path itself, over the whole episode: the cache holds its frames bit for bit
                    arr[start:start + n] = resize_frames(reader.get_video_frames(ep.episode_index, np.arange(n), k),
                                                         (H, W))
                    if bar is not None:
                        bar.update(n)
                arr.flush()
                del arr
            index = {"key": key, "inputs": inputs, "image_size": [H, W], "num_frames": offset, "episodes": episodes,
                     "files": files, "seconds": round(time.perf_counter() - t0, 2)}
            (tmp / _INDEX).write_text(json.dumps(index, indent=1))
            if not cls._complete(folder, key, video_keys):  # else another process (a DDP rank) finished first
                if folder.exists():  # an incomplete folder under this key's name
                    shutil.rmtree(folder)
                try:
                    os.replace(tmp, folder)
                except OSError:
                    if not cls._complete(folder, key, video_keys):
                        raise
        finally:
            if bar is not None:
                bar.close()
            shutil.rmtree(tmp, ignore_errors=True)
        size = sum(f.stat().st_size for f in folder.iterdir())
        log.info("frame cache %s: %d frames x %d cameras at %dx%d, %.0f MB, built in %.1f s -> %s", name, offset,
                 len(video_keys), H, W, size / 2**20, time.perf_counter() - t0, folder)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
