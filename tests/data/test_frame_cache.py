"""The frame cache (`data.frame_cache`): the decode path's values bit for bit, rebuilt when its key changes, and a
half-written cache never read (gala_exp.data.frame_cache)."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
import torch

from gala_exp.data.datamodule import GalaDataModule
from gala_exp.data.frame_cache import FrameCache
from gala_exp.data.sources import resize_frames

CAMERAS = {"human": {"observation.images.ego_view": 0},
           "robotiq": {"observation.images.exterior_1_left": 0, "observation.images.wrist_left": 1},
           "gr1": {"observation.images.ego_view": 0},
           "inspire": {"observation.images.front": 0}}
EMBODIMENTS = {"human": "human_hand", "robotiq": "robotiq_2f85", "gr1": "gr1_fourier", "inspire": "inspire"}
SIZE = (64, 80)  # not the corpus' 96x96: the resize (and its rounding to uint8) is exercised


def sources(data_dir):
    return {n: {"embodiment": EMBODIMENTS[n], "root": str(data_dir / "mini" / n), "cameras": CAMERAS[n]}
            for n in CAMERAS}


def make_dm(data_dir, **kw):
    return GalaDataModule(sources(data_dir), num_views=2, image_size=SIZE, num_points=64, batch_size=8, num_workers=0,
                          weighting="uniform", augment=None, seed=3, min_val_episodes=1, **kw)


def test_cached_batches_equal_decoded_batches(tiny_data_dir, tmp_path):
    plain, cached = make_dm(tiny_data_dir), make_dm(tiny_data_dir, frame_cache=True, frame_cache_dir=tmp_path / "fc")
    plain.setup(), cached.setup()
    assert all(s.frame_cache is not None for s in cached.sources)
    assert all(s.frame_cache is None for s in plain.sources)
    for a, b in zip(plain.train_dataloader(), cached.train_dataloader()):
        assert a.keys() == b.keys()
        for k in a:
            if torch.is_tensor(a[k]):
                assert a[k].dtype == b[k].dtype and torch.equal(a[k], b[k]), k
            else:
                assert a[k] == b[k], k
    assert a["image"].dtype == torch.uint8 and a["image"].shape[-2:] == SIZE
    # and every frame of every camera: the cache is the decode path's own
    for s in cached.sources:
        for key in s.cameras:
            for ep in s.reader.episodes:
                idx = np.arange(ep.length)
                want = resize_frames(s.reader.get_video_frames(ep.episode_index, idx, key), SIZE)
                np.testing.assert_array_equal(s.frame_cache.frames(ep.episode_index, idx, key), want)


def open_gr1(data_dir, cache_dir, size=SIZE):
    dm = make_dm(data_dir)
    dm.source_configs = [c for c in dm.source_configs if c.name == "gr1"]
    dm.setup()
    s = dm.sources[0]
    return s, FrameCache.open(cache_dir, "gr1", s.reader, list(s.cameras), size, progress=False)


def test_changed_key_rebuilds_and_drops_the_old_cache(tiny_data_dir, tmp_path):
    cache_dir = tmp_path / "fc"
    s, first = open_gr1(tiny_data_dir, cache_dir)
    assert open_gr1(tiny_data_dir, cache_dir)[1].folder == first.folder  # same key: reused
    other = open_gr1(tiny_data_dir, cache_dir, size=(32, 32))[1]  # another image size: another key
    assert other.folder != first.folder and not first.folder.exists() and other.image_size == (32, 32)
    # the source changed on disk (a video file rewritten): the key changes, the cache is rebuilt
    video = next(iter(s.reader.episodes[0].videos.values())).path
    st = os.stat(video)
    try:
        os.utime(video, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        rebuilt = open_gr1(tiny_data_dir, cache_dir, size=(32, 32))[1]
    finally:
        os.utime(video, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert rebuilt.folder != other.folder and rebuilt.key != other.key and not other.folder.exists()
    assert [p.name for p in cache_dir.iterdir()] == [rebuilt.folder.name]


def test_half_written_cache_is_never_used(tiny_data_dir, tmp_path, monkeypatch):
    cache_dir = tmp_path / "fc"
    s, good = open_gr1(tiny_data_dir, cache_dir)
    folder, key = good.folder, good.key
    ep = s.reader.episodes[0]
    key_cam = next(iter(s.cameras))
    want = resize_frames(s.reader.get_video_frames(ep.episode_index, np.arange(ep.length), key_cam), SIZE)

    # a crash mid-build: nothing under the final name, the temporary folder removed
    shutil.rmtree(folder)
    calls = {"n": 0}
    real = type(s.reader).get_video_frames

    def dying(self, *a, **k):
        calls["n"] += 1
        if calls["n"] > 1:
            raise KeyboardInterrupt("killed mid-build")
        return real(self, *a, **k)

    monkeypatch.setattr(type(s.reader), "get_video_frames", dying)
    with pytest.raises(KeyboardInterrupt):
        FrameCache.open(cache_dir, "gr1", s.reader, list(s.cameras), SIZE, progress=False)
    monkeypatch.undo()
    assert list(cache_dir.iterdir()) == []

    # what a hard kill leaves (a temporary folder of a dead process) and a final folder whose array is truncated
    # under a matching index: neither is read, the cache is rebuilt with the decode path's values
    dead = cache_dir / f".{folder.name}.tmp-999999999"
    dead.mkdir()
    (dead / "junk.npy").write_bytes(b"\x93NUMPY")
    shutil.copytree(dead, folder)  # a folder under the final name...
    index = {"key": key, "image_size": list(SIZE), "num_frames": s.reader.num_frames, "episodes": {},
             "files": {key_cam: "junk.npy"}}
    (folder / "index.json").write_text(json.dumps(index))  # ...with a matching key but a truncated array
    cache = FrameCache.open(cache_dir, "gr1", s.reader, list(s.cameras), SIZE, progress=False)
    assert cache.folder == folder and not dead.exists()
    np.testing.assert_array_equal(cache.frames(ep.episode_index, np.arange(ep.length), key_cam), want)


def test_frame_cache_needs_a_folder(tiny_data_dir):
    with pytest.raises(ValueError, match="frame_cache_dir"):
        make_dm(tiny_data_dir, frame_cache=True)
