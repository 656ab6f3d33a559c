"""Episodes encoded ahead of the writer (a conversion worker's mp4s) make the same dataset as frames handed to the
writer: the same decoded frames, the same statistics, in v3.0 (remuxed into shared files) and v2.0 (one file each);
a pre-encoded file that does not fit the dataset is refused with what is wrong."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gala_exp.lerobot import LeRobotWriter, open_dataset
from gala_exp.lerobot.writer import encode_episode_video

CAM = "observation.images.ego_view"


def _features(h=24, w=32):
    return {"observation.state": {"dtype": "float32", "shape": [3], "names": ["a", "b", "c"]},
            CAM: {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channel"]}}


def _episodes(seed=0, lengths=(7, 11, 5)):
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=(n, 3)).astype(np.float32), rng.integers(0, 255, (n, 24, 32, 3), dtype=np.uint8))
            for n in lengths]


@pytest.mark.parametrize("version", ["v3.0", "v2.0"])
def test_pre_encoded_episodes_make_the_same_dataset(tmp_path, version):
    eps = _episodes()
    with LeRobotWriter.create(tmp_path / "frames", fps=15, features=_features(), version=version) as w:
        for s, v in eps:
            w.add_episode({"observation.state": s}, {CAM: v}, task="pick")
    with LeRobotWriter.create(tmp_path / "encoded", fps=15, features=_features(), version=version) as w:
        for i, (s, v) in enumerate(eps):
            enc = encode_episode_video(tmp_path / "work" / f"{i}.mp4", v, 15)
            w.add_episode({"observation.state": s}, {CAM: enc}, task="pick")
    a, b = open_dataset(tmp_path / "frames", video_keys=[CAM]), open_dataset(tmp_path / "encoded", video_keys=[CAM])
    assert a.num_episodes == b.num_episodes == 3
    for e, (s, v) in enumerate(eps):
        idx = np.arange(len(s))
        fa, fb = a.get_video_frames(e, idx, CAM), b.get_video_frames(e, idx, CAM)
        np.testing.assert_array_equal(fa, fb)  # the same encoder, the same bits
        np.testing.assert_allclose(b.get_frames(e, idx, ["observation.state"])["observation.state"], s)
    sa = json.loads((tmp_path / "frames" / "meta" / "stats.json").read_text())  # both versions write it
    sb = json.loads((tmp_path / "encoded" / "meta" / "stats.json").read_text())
    assert sa.keys() == sb.keys() and CAM in sa
    for k in sa:
        for stat in sa[k]:
            np.testing.assert_allclose(sb[k][stat], sa[k][stat], rtol=1e-12)
    assert (tmp_path / "work" / "0.mp4").is_file()  # the worker's file is copied, not taken


def test_a_pre_encoded_video_that_does_not_fit_is_refused(tmp_path):
    (s, v), = _episodes(lengths=(6,))
    wrong_size = encode_episode_video(tmp_path / "a.mp4", v[:, :16], 15)
    wrong_fps = encode_episode_video(tmp_path / "b.mp4", v, 30)
    with LeRobotWriter.create(tmp_path / "ds", fps=15, features=_features()) as w:
        with pytest.raises(ValueError, match="pixels"):
            w.add_episode({"observation.state": s}, {CAM: wrong_size}, task="pick")
        with pytest.raises(ValueError, match="fps"):
            w.add_episode({"observation.state": s}, {CAM: wrong_fps}, task="pick")
        with pytest.raises(ValueError, match="frames"):
            w.add_episode({"observation.state": s[:5]}, {CAM: encode_episode_video(tmp_path / "c.mp4", v, 15)},
                          task="pick")
        w.add_episode({"observation.state": s}, {CAM: encode_episode_video(tmp_path / "d.mp4", v, 15)}, task="pick")
    assert open_dataset(tmp_path / "ds").num_episodes == 1
