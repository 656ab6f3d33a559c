"""LeRobot format compatibility: our reader against what lerobot 0.4.4 wrote and read back, our writers against
lerobot's schema and our own reader, GR00T's v2.0 layout, and every bad-input error."""

from __future__ import annotations

import json
import pickle
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from gala_exp.synth.sample_datasets import (
    DROID_CAMERAS,
    droid_features,
    gr1_reference_meta,
    make_droid_v30,
    smooth_video,
)
from gala_exp.lerobot import (
    DEFAULT_FEATURES,
    LeRobotFormatError,
    LeRobotWriter,
    open_dataset,
    select_groups,
)
from gala_exp.lerobot.video import VideoDecodeError, decode_all, decode_frames, encode_video

# lerobot decoded the reference with torchcodec (FFmpeg); we decode with PyAV (FFmpeg). Only the YUV->RGB
# conversion may differ, by a rounding step: mean |diff| < 1/255 and max |diff| <= 4/255 (measured: 0).
REF_MEAN_TOL, REF_MAX_TOL = 1 / 255, 4 / 255
# Our own H.264 (crf 23, yuv420p) round trip of the smooth 36x64 fixture frames, in uint8 levels (measured: mean
# ~2 at 36x64, ~3.2 at 32x32, max ~26; chroma subsampling around the coloured disc dominates).
CODEC_MEAN_TOL, CODEC_MAX_TOL = 4.0, 48


@pytest.fixture(scope="module")
def lerobot_written(reference):
    root = reference / "lerobot_written" / "droid_v30"
    return root, np.load(root.parent / "droid_v30.expected.npz")


# --------------------------------------------------------------------------------------------------------------
# The dataset lerobot wrote
# --------------------------------------------------------------------------------------------------------------


def test_reads_lerobot_written_v30_like_lerobot(lerobot_written):
    root, exp = lerobot_written
    ds = open_dataset(root)
    assert (ds.version, ds.fps, len(ds), ds.num_episodes) == ("v3.0", 15.0, 143, 3)
    keys = [k for k in exp.files if k.startswith("img::")]
    assert sorted(ds.video_keys) == sorted(k[5:] for k in keys)
    for j, i in enumerate(exp["index"]):
        item = ds[int(i)]
        assert int(item["index"]) == exp["index"][j]
        assert int(item["episode_index"]) == exp["episode"][j]
        assert int(item["frame_index"]) == exp["frame"][j]
        assert item["observation.state"].dtype == torch.float32 and item["index"].dtype == torch.int64
        np.testing.assert_array_equal(item["observation.state"].numpy(), exp["state"][j])
        np.testing.assert_array_equal(item["action"].numpy(), exp["action"][j])
        for k in keys:
            img = item[k[5:]]
            assert img.dtype == torch.float32 and tuple(img.shape) == exp[k][j].shape  # (3, 48, 80) CHW
            diff = np.abs(img.numpy() - exp[k][j])
            assert diff.mean() < REF_MEAN_TOL and diff.max() <= REF_MAX_TOL, (k, j, diff.mean(), diff.max())
        assert item["task"] == ds.tasks[int(item["task_index"])]
    # The two cameras hold different pictures and must not be swapped or merged.
    a, b = (exp[k] for k in keys)
    assert np.abs(a - b).mean() > 0.02


def test_reference_metadata(lerobot_written):
    root, _ = lerobot_written
    ds = open_dataset(root)
    assert ds.tasks == {0: "put the marker in the cup", 1: "close the drawer", 2: "wipe the table"}
    assert [(e.episode_index, e.length, e.dataset_from_index, e.dataset_to_index) for e in ds.episodes] == [
        (0, 44, 0, 44), (1, 45, 44, 89), (2, 54, 89, 143)]
    assert [e.tasks for e in ds.episodes] == [(t,) for t in ds.tasks.values()]
    assert ds.modality is None
    # stats.json as lerobot aggregated it; our reader exposes it unchanged.
    raw = json.loads((root / "meta" / "stats.json").read_text())
    np.testing.assert_array_equal(ds.stats["observation.state"]["mean"], raw["observation.state"]["mean"])
    frames = ds.get_frames(1, [0, 10, 44], keys=["index", "frame_index", "observation.state"])
    np.testing.assert_array_equal(frames["index"], [44, 54, 88])
    np.testing.assert_array_equal(frames["frame_index"], [0, 10, 44])
    np.testing.assert_array_equal(frames["observation.state"][1], ds[54]["observation.state"].numpy())


def test_stats_computation_matches_lerobot_on_reference(lerobot_written):
    """Our stats formulas (min/max/mean/population std/count, pooled aggregation) against lerobot's stats.json."""
    from gala_exp.lerobot import aggregate_stats, compute_episode_stats

    root, _ = lerobot_written
    ds = open_dataset(root, video_keys=[])
    per_ep = [compute_episode_stats(ds.get_frames(e.episode_index, np.arange(e.length),
                                                  keys=["observation.state", "index"]), ds.features)
              for e in ds.episodes]
    ours = aggregate_stats(per_ep)
    for k in ("observation.state", "index"):
        for s in ("min", "max", "mean", "std", "count"):
            np.testing.assert_allclose(ours[k][s], ds.stats[k][s], rtol=1e-6, atol=1e-7, err_msg=f"{k}/{s}")


# --------------------------------------------------------------------------------------------------------------
# Our v3.0 writer
# --------------------------------------------------------------------------------------------------------------


def _file_sizes(root, pattern):
    return [p.stat().st_size for p in sorted(root.glob(pattern))]


@pytest.fixture(scope="module")
def rolled_droid(tmp_path_factory):
    """DROID v3.0 written with limits of ~2.5 episodes' size, measured from a first write with default limits,
    so the writer must put several episodes in a file and open several files."""
    lengths = [20, 22, 24, 21, 23, 20, 22]
    probe = make_droid_v30(tmp_path_factory.mktemp("probe") / "ds", lengths=lengths)
    data_mb = sum(_file_sizes(probe.root, "data/*/*.parquet")) / len(lengths) * 2.5 / 2**20
    video_mb = sum(_file_sizes(probe.root, f"videos/{DROID_CAMERAS[0]}/*/*.mp4")) / len(lengths) * 2.5 / 2**20
    return make_droid_v30(tmp_path_factory.mktemp("rolled") / "ds", lengths=lengths,
                          data_files_size_in_mb=data_mb, video_files_size_in_mb=video_mb)


def test_v30_writer_rolls_files_over_by_size(rolled_droid):
    ds = open_dataset(rolled_droid)
    data_files = sorted(rolled_droid.root.glob("data/chunk-000/file-*.parquet"))
    assert len(data_files) >= 2
    per_file = [sum(e.data_path == f for e in ds.episodes) for f in data_files]
    assert max(per_file) >= 2 and sum(per_file) == 7
    for key in DROID_CAMERAS:
        files = sorted(rolled_droid.root.glob(f"videos/{key}/chunk-000/file-*.mp4"))
        spans = [e.videos[key] for e in ds.episodes]
        assert len(files) >= 2 and len({s.path for s in spans}) == len(files)
        assert any(s.from_timestamp > 0 for s in spans)  # a later episode inside a shared file
        # Episodes of one file sit back to back: each starts where the previous one ended.
        for a, b in zip(spans, spans[1:]):
            if a.path == b.path:
                assert b.from_timestamp == pytest.approx(a.to_timestamp)
    # Rows of the episode table agree with the data: from/to indices contiguous over the dataset.
    assert [e.dataset_from_index for e in ds.episodes] == list(np.cumsum([0] + [e.length for e in ds.episodes])[:-1])


def test_v30_writer_round_trips(rolled_droid):
    ds = open_dataset(rolled_droid)
    assert ds.num_frames == sum(len(e["frames"]["action"]) for e in rolled_droid.episodes)
    for e, (ep, written) in enumerate(zip(ds.episodes, rolled_droid.episodes)):
        n = ep.length
        got = ds.get_frames(e, np.arange(n))
        np.testing.assert_array_equal(got["observation.state"], written["frames"]["observation.state"])
        np.testing.assert_array_equal(got["action"], written["frames"]["action"])
        np.testing.assert_array_equal(got["frame_index"], np.arange(n))
        np.testing.assert_allclose(got["timestamp"], np.arange(n) / 15, atol=1e-6)
        assert ds.tasks[int(got["task_index"][0])] == written["task"] == ep.tasks[0]
        videos = {k: ds.get_video_frames(e, np.arange(n), k).astype(int) for k in DROID_CAMERAS}
        for k, v in videos.items():
            err = np.abs(v - written["videos"][k])
            assert err.mean() < CODEC_MEAN_TOL and err.max() <= CODEC_MAX_TOL, (e, k, err.mean(), err.max())
            # Kept apart: each decoded camera is far closer to its own source than to any other camera.
            for other in DROID_CAMERAS:
                if other != k:
                    assert np.abs(v - written["videos"][other]).mean() > 5 * err.mean() + 5
    # __getitem__ agrees with get_frames / get_video_frames.
    ep = ds.episodes[3]
    item = ds[ep.dataset_from_index + 5]
    assert (int(item["episode_index"]), int(item["frame_index"])) == (3, 5)
    np.testing.assert_array_equal(item["observation.state"].numpy(), rolled_droid.episodes[3]["frames"]
                                  ["observation.state"][5])
    for k in DROID_CAMERAS:
        np.testing.assert_array_equal((item[k] * 255).round().numpy().astype(np.uint8).transpose(1, 2, 0),
                                      ds.get_video_frames(3, [5], k)[0])


def test_v30_writer_schema_matches_lerobot(lerobot_written, tmp_path):
    """Written with the reference's own features, every schema element equals what lerobot 0.4.4 wrote."""
    ref_root, _ = lerobot_written
    ref_info = json.loads((ref_root / "meta" / "info.json").read_text())
    feats = {k: {x: y for x, y in f.items() if x != "info"} for k, f in ref_info["features"].items()
             if k not in DEFAULT_FEATURES}
    cams = [k for k, f in feats.items() if f["dtype"] == "video"]
    root = tmp_path / "ds"
    rng = np.random.default_rng(0)
    with LeRobotWriter.create(root, fps=15, features=feats, robot_type="Franka", show_progress=False,
                              data_files_size_in_mb=0.001, video_files_size_in_mb=0.001) as w:
        for e, task in enumerate(["put the marker in the cup", "close the drawer", "wipe the table"]):
            state = rng.uniform(-0.5, 0.5, (30, 8)).astype(np.float32)
            w.add_episode({"observation.state": state, "action": state},
                          {k: smooth_video(30, (48, 80), i, e) for i, k in enumerate(cams)}, task=task)

    info = json.loads((root / "meta" / "info.json").read_text())
    assert list(info) == list(ref_info)
    for k in ("codebase_version", "robot_type", "total_episodes", "total_tasks", "chunks_size", "data_path",
              "video_path", "fps", "splits", "data_files_size_in_mb", "video_files_size_in_mb"):
        assert info[k] == ref_info[k], k
    assert list(info["features"]) == list(ref_info["features"])
    for k, f in ref_info["features"].items():
        if f["dtype"] == "video":
            assert list(info["features"][k]) == list(f)
            assert {x: y for x, y in info["features"][k]["info"].items() if x != "video.codec"} == {
                x: y for x, y in f["info"].items() if x != "video.codec"}
            assert info["features"][k]["info"]["video.codec"] == "h264"  # ours; lerobot's av1 is optional here
        else:
            assert info["features"][k] == f, k

    def schema(p):
        return pq.read_schema(p)

    ours, ref = (schema(r / "meta/episodes/chunk-000/file-000.parquet") for r in (root, ref_root))
    assert ours.names == ref.names
    assert [str(t) for t in ours.types] == [str(t) for t in ref.types]
    ours, ref = (schema(r / "data/chunk-000/file-000.parquet") for r in (root, ref_root))
    assert ours.equals(ref, check_metadata=False)
    hf = [json.loads(s.metadata[b"huggingface"])["info"]["features"] for s in (ours, ref)]
    assert hf[0] == hf[1]
    ours, ref = (pq.read_table(r / "meta/tasks.parquet") for r in (root, ref_root))
    assert ours.schema.equals(ref.schema, check_metadata=False)
    assert ours.to_pylist() == ref.to_pylist()  # same tasks in the same order -> identical tables
    md = [json.loads(t.schema.metadata[b"pandas"]) for t in (ours, ref)]
    assert md[0]["index_columns"] == md[1]["index_columns"] == ["__index_level_0__"]
    ours, ref = (json.loads((r / "meta/stats.json").read_text()) for r in (root, ref_root))
    assert set(ours) == set(ref)
    for k in ref:
        assert list(ours[k]) == list(ref[k]), k
        for s in ref[k]:
            assert np.shape(ours[k][s]) == np.shape(ref[k][s]), (k, s)
    # Tiny limits: like lerobot, one data file and one video file per episode.
    assert len(list(root.glob("data/chunk-000/*.parquet"))) == 3
    assert len(list(root.glob(f"videos/{cams[0]}/chunk-000/*.mp4"))) == 3


def test_v30_stats_json_is_the_data_statistics(droid_v30):
    ds = open_dataset(droid_v30)
    state = np.concatenate([e["frames"]["observation.state"] for e in droid_v30.episodes]).astype(np.float64)
    st = ds.stats["observation.state"]
    np.testing.assert_allclose(st["mean"], state.mean(0), rtol=1e-10)
    np.testing.assert_allclose(st["std"], state.std(0), rtol=1e-8)
    np.testing.assert_array_equal(st["min"], state.min(0))
    assert st["count"].tolist() == [len(state)]
    img = np.concatenate([e["videos"][DROID_CAMERAS[1]] for e in droid_v30.episodes]) / 255.0
    np.testing.assert_allclose(ds.stats[DROID_CAMERAS[1]]["mean"].reshape(3), img.reshape(-1, 3).mean(0), rtol=1e-10)


# --------------------------------------------------------------------------------------------------------------
# GR00T v2.0 / v2.1
# --------------------------------------------------------------------------------------------------------------


def test_gr1_v20_opens_with_groot_schema(gr1_v20):
    ref = gr1_reference_meta()
    ds = open_dataset(gr1_v20)
    assert (ds.version, ds.fps, ds.num_episodes) == ("v2.0", 20.0, 3)
    assert ds.modality == ref["modality"]
    assert "frame_index" not in ds.features  # as in the real GR1 info.json
    assert set(ds.tasks.values()) <= set(ref["tasks"])
    assert [list(e.tasks) for e in ds.episodes] == [e["tasks"] for e in ref["episodes"][:3]]
    item = ds[ds.episodes[1].dataset_from_index + 7]
    assert int(item["frame_index"]) == 7 and int(item["episode_index"]) == 1  # derived: no such column
    assert item["observation.state"].shape == (44,) and item["observation.state"].dtype == torch.float32
    assert item["annotation.human.validity"].dtype == torch.int64
    assert ds.tasks[int(item["annotation.human.validity"])] == "valid"
    assert ds.tasks[int(item["annotation.human.action.task_description"])] == item["task"] == gr1_v20.episodes[1][
        "task"]
    assert item["next.done"].dtype == torch.bool
    written = gr1_v20.episodes[1]["frames"]["observation.state"]
    np.testing.assert_array_equal(item["observation.state"].numpy(), written[7].astype(np.float32))
    frames = ds.get_frames(1, [0, 7, 23])
    assert frames["observation.state"].dtype == np.float64  # stored precision kept
    np.testing.assert_array_equal(frames["observation.state"], written[[0, 7, 23]])
    np.testing.assert_array_equal(frames["frame_index"], [0, 7, 23])


def test_gr1_modality_groups(gr1_v20):
    ds = open_dataset(gr1_v20, video_keys=[])
    state = ds.get_frames(0, np.arange(5))["observation.state"]  # (5, 44)
    g = select_groups(state, ds.modality, "state")
    np.testing.assert_array_equal(g["left_hand"], state[:, 7:13])
    np.testing.assert_array_equal(g["right_hand"], state[:, 29:35])
    np.testing.assert_array_equal(g["left_arm"], state[:, 0:7])
    assert list(g) == ["left_arm", "left_hand", "left_leg", "neck", "right_arm", "right_hand", "right_leg", "waist"]
    order = sorted(ds.modality["state"].items(), key=lambda kv: kv[1]["start"])
    np.testing.assert_array_equal(np.concatenate([g[k] for k, _ in order], -1), state)  # a partition of the 44
    t = torch.from_numpy(ds.get_frames(0, [3])["action"])
    assert torch.equal(select_groups(t, ds.modality, "action")["right_hand"], t[:, 29:35])
    with pytest.raises(KeyError, match="video"):
        select_groups(state, {"state": {}}, "video")
    with pytest.raises(ValueError, match="right_hand"):
        select_groups(state[:, :30], ds.modality, "state")


def test_gr1_video_round_trip_and_short_key(gr1_v20):
    ds = open_dataset(gr1_v20, video_keys=["ego_view"])  # GR00T's short name, through modality.json
    assert ds.video_keys == ["observation.images.ego_view"]
    for e, w in enumerate(gr1_v20.episodes):
        v = ds.get_video_frames(e, np.arange(24), "observation.images.ego_view").astype(int)
        err = np.abs(v - w["videos"]["observation.images.ego_view"])
        assert err.mean() < CODEC_MEAN_TOL and err.max() <= CODEC_MAX_TOL
    assert "observation.images.egoview" not in ds[0]


def test_v21_with_episodes_stats(gr1_v21):
    root = gr1_v21.root
    assert (root / "meta" / "episodes_stats.jsonl").is_file() and not (root / "meta" / "stats.json").exists()
    ds = open_dataset(gr1_v21)
    assert ds.version == "v2.1" and ds.num_episodes == 2
    state = np.concatenate([e["frames"]["observation.state"] for e in gr1_v21.episodes])
    np.testing.assert_allclose(ds.stats["observation.state"]["mean"], state.mean(0), rtol=1e-12)
    np.testing.assert_allclose(ds.stats["observation.state"]["std"], state.std(0), rtol=1e-9)
    assert ds.stats["observation.state"]["count"].tolist() == [48]
    np.testing.assert_array_equal(ds.get_frames(1, [4])["observation.state"][0],
                                  gr1_v21.episodes[1]["frames"]["observation.state"][4])


# --------------------------------------------------------------------------------------------------------------
# Random access video decoding
# --------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("codec", ["h264", "av1"])
def test_random_access_decode_equals_sequential(tmp_path, codec):
    frames = smooth_video(90, (32, 48), 1, 7)
    path = tmp_path / "v.mp4"
    encode_video(path, frames, 15, codec=codec, gop=12)  # long GOP: most targets need decoding from a keyframe
    seq, times = decode_all(path)
    np.testing.assert_allclose(times, np.arange(90) / 15, atol=1e-9)
    rng = np.random.default_rng(0)
    idx = np.concatenate([rng.integers(0, 90, 12), [89, 0, 45, 45, 13, 14]])  # unsorted, repeats, far apart
    got = decode_frames(path, idx / 15)
    np.testing.assert_array_equal(got, seq[idx])


def test_get_video_frames_inside_shared_file_equals_sequential(rolled_droid):
    ds = open_dataset(rolled_droid)
    ep = next(e for e in ds.episodes if e.videos[DROID_CAMERAS[2]].from_timestamp > 0)
    span = ep.videos[DROID_CAMERAS[2]]
    seq, times = decode_all(span.path)
    first = int(np.argmin(np.abs(times - span.from_timestamp)))
    idx = np.array([ep.length - 1, 3, 0, 11])
    np.testing.assert_array_equal(ds.get_video_frames(ep.episode_index, idx, DROID_CAMERAS[2]), seq[first + idx])


def test_timestamp_outside_video_is_an_error(tmp_path):
    path = tmp_path / "v.mp4"
    encode_video(path, smooth_video(10, (16, 16), 0, 0), 10)
    with pytest.raises(VideoDecodeError, match="tolerance"):
        decode_frames(path, [2.5])
    with pytest.raises(VideoDecodeError, match="tolerance"):
        decode_frames(path, [0.05])  # between two frames, 50 ms from both


def test_pickle_and_worker_processes(droid_v30):
    ds = open_dataset(droid_v30)
    parent = ds[30]  # opens containers in the parent before forking workers
    clone = pickle.loads(pickle.dumps(ds))
    assert torch.equal(clone[30][DROID_CAMERAS[0]], parent[DROID_CAMERAS[0]])
    loader = torch.utils.data.DataLoader(torch.utils.data.Subset(ds, [30, 2, 61]), batch_size=None,
                                         num_workers=2, multiprocessing_context="fork")
    items = list(loader)
    for item, i in zip(items, [30, 2, 61]):
        ref = ds[i]
        for k in DROID_CAMERAS + ("observation.state",):
            assert torch.equal(item[k], ref[k]), (i, k)


# --------------------------------------------------------------------------------------------------------------
# Bad input: one clear error each
# --------------------------------------------------------------------------------------------------------------


def test_unsupported_version_checked_first(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text(json.dumps({"codebase_version": "v1.6", "fps": 10}))
    # Nothing else exists: the version error must come before any missing-file error.
    with pytest.raises(LeRobotFormatError, match=r"info\.json.*'v1\.6'.*v2\.0, v2\.1, v3\.0"):
        open_dataset(tmp_path)


def test_unsupported_version_of_a_real_layout(droid_v30, copy_dataset):
    root = copy_dataset(droid_v30)
    info = json.loads((root / "meta/info.json").read_text())
    info["codebase_version"] = "v4.0"
    (root / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(LeRobotFormatError, match="v4.0"):
        open_dataset(root)


def test_hub_id_is_refused_without_network():
    with pytest.raises(ValueError, match=r"(?s)Hub id.*network.*meta/info\.json"):
        open_dataset("lerobot/droid")


def test_missing_folder_and_info(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        open_dataset(tmp_path / "nowhere" / "ds")
    with pytest.raises(FileNotFoundError, match=r"meta/info\.json"):
        open_dataset(tmp_path)


@pytest.mark.parametrize("which", ["v3", "v2"])
def test_missing_parquet(which, droid_v30, gr1_v20, copy_dataset):
    root = copy_dataset(droid_v30 if which == "v3" else gr1_v20)
    victim = sorted(root.glob("data/*/*.parquet"))[-1]
    victim.unlink()
    with pytest.raises(FileNotFoundError, match=str(victim.relative_to(root))):
        open_dataset(root)


@pytest.mark.parametrize("which", ["v3", "v2"])
def test_corrupt_parquet(which, droid_v30, gr1_v20, copy_dataset):
    root = copy_dataset(droid_v30 if which == "v3" else gr1_v20)
    victim = sorted(root.glob("data/*/*.parquet"))[-1]
    victim.write_bytes(b"this is not parquet" * 50)
    ds = open_dataset(root)  # only existence is checked at open (big datasets have many files)
    with pytest.raises(LeRobotFormatError, match=f"corrupt.*{victim.name}"):
        ds[len(ds) - 1]


def test_corrupt_episode_table(droid_v30, copy_dataset):
    root = copy_dataset(droid_v30)
    victim = root / "meta/episodes/chunk-000/file-000.parquet"
    victim.write_bytes(b"\x00garbage" * 100)
    with pytest.raises(LeRobotFormatError, match=f"corrupt.*{victim.name}"):
        open_dataset(root)


def test_missing_video(droid_v30, copy_dataset):
    root = copy_dataset(droid_v30)
    victim = root / f"videos/{DROID_CAMERAS[1]}/chunk-000/file-000.mp4"
    victim.unlink()
    with pytest.raises(FileNotFoundError, match=f"{DROID_CAMERAS[1]}.*file-000.mp4"):
        open_dataset(root)
    ds = open_dataset(root, video_keys=[DROID_CAMERAS[0]])  # the other cameras still open
    assert ds[3][DROID_CAMERAS[0]].shape == (3, 36, 64)


def test_corrupt_video(gr1_v20, copy_dataset):
    root = copy_dataset(gr1_v20)
    victim = root / "videos/chunk-000/observation.images.ego_view/episode_000001.mp4"
    victim.write_bytes(np.random.default_rng(0).integers(0, 255, 5000, dtype=np.uint8).tobytes())
    ds = open_dataset(root)
    ds[3]  # other episodes unaffected
    with pytest.raises(VideoDecodeError, match=f"corrupt.*{victim.name}"):
        ds[ds.episodes[1].dataset_from_index + 2]


def test_truncated_video_names_file_and_timestamp(droid_v30, copy_dataset):
    root = copy_dataset(droid_v30)
    ds = open_dataset(root)
    ep = ds.episodes[-1]
    span = ep.videos[DROID_CAMERAS[0]]
    frames, _ = decode_all(span.path)
    encode_video(span.path, frames[: len(frames) - 5], 15)  # the last 5 frames are gone
    ds = open_dataset(root)
    ds.get_video_frames(ep.episode_index, [0, ep.length - 6], DROID_CAMERAS[0])
    with pytest.raises(VideoDecodeError, match=f"{span.path.name}.*timestamp"):
        ds.get_video_frames(ep.episode_index, [ep.length - 1], DROID_CAMERAS[0])


def test_unknown_video_key(droid_v30):
    with pytest.raises(KeyError, match=r"observation\.images\.nope.*wrist_left"):
        open_dataset(droid_v30, video_keys=["observation.images.nope"])
    with pytest.raises(KeyError, match="observation.state"):  # a feature, but not a video
        open_dataset(droid_v30, video_keys="observation.state")
    ds = open_dataset(droid_v30)
    with pytest.raises(KeyError, match="exterior_1_left"):
        ds.get_video_frames(0, [0], "observation.images.top")


def test_bad_indices(droid_v30):
    ds = open_dataset(droid_v30, video_keys=[])
    with pytest.raises(IndexError):
        ds[len(ds)]
    with pytest.raises(IndexError, match="episode 0"):
        ds.get_frames(0, [0, ds.episodes[0].length])
    with pytest.raises(KeyError, match="episode 99"):
        ds.get_frames(99, [0])
    with pytest.raises(KeyError, match="observation.velocity"):
        ds.get_frames(0, [0], keys=["observation.velocity"])
    assert int(ds[-1]["index"]) == len(ds) - 1


def test_writer_rejects_bad_episodes(tmp_path):
    feats = droid_features((16, 16), cameras=("observation.images.wrist_left",))
    w = LeRobotWriter.create(tmp_path / "ds", fps=15, features=feats, show_progress=False)
    state = np.zeros((10, 8), np.float32)
    video = {"observation.images.wrist_left": np.zeros((10, 16, 16, 3), np.uint8)}
    ok = {"observation.state": state, "action": state}
    with pytest.raises(ValueError, match=r"observation\.state.*\(10, 8\)"):
        w.add_episode({**ok, "observation.state": state[:, :7]}, video, task="t")
    with pytest.raises(ValueError, match="undeclared.*gripper"):
        w.add_episode({**ok, "gripper": state[:, 0]}, video, task="t")
    with pytest.raises(ValueError, match="action.*missing"):
        w.add_episode({"observation.state": state}, video, task="t")
    with pytest.raises(ValueError, match="wrist_left.*uint8"):
        w.add_episode(ok, {"observation.images.wrist_left": np.zeros((10, 16, 8, 3), np.uint8)}, task="t")
    with pytest.raises(ValueError, match="different lengths"):
        w.add_episode({**ok, "action": state[:9]}, video, task="t")
    bad = state.copy()
    bad[4, 2] = np.nan
    with pytest.raises(ValueError, match="non-finite.*frame 4"):
        w.add_episode({**ok, "action": bad}, video, task="t")
    with pytest.raises(ValueError, match="task"):
        w.add_episode(ok, video)
    w.add_episode(ok, video, task="t")
    w.finalize()
    assert open_dataset(tmp_path / "ds").num_episodes == 1
    with pytest.raises(FileExistsError):
        LeRobotWriter.create(tmp_path / "ds", fps=15, features=feats)


def test_interrupted_write_leaves_no_valid_dataset(tmp_path):
    feats = droid_features((16, 16), cameras=("observation.images.wrist_left",))
    root = tmp_path / "ds"
    state = np.zeros((10, 8), np.float32)
    with pytest.raises(RuntimeError, match="crash"):
        with LeRobotWriter.create(root, fps=15, features=feats, show_progress=False) as w:
            w.add_episode({"observation.state": state, "action": state},
                          {"observation.images.wrist_left": np.zeros((10, 16, 16, 3), np.uint8)}, task="t")
            raise RuntimeError("crash")
    assert not (root / "meta" / "info.json").exists()
    assert not [p for p in root.rglob("*") if p.is_file() and ".tmp" in p.name]
    with pytest.raises(FileNotFoundError, match="info.json"):
        open_dataset(root)


def test_parquet_image_feature(tmp_path):
    """lerobot stores `image` features in the parquet as {"bytes": PNG, "path": None}; [i] gives float32 CHW."""
    import io

    import pyarrow as pa
    from PIL import Image

    written = make_droid_v30(tmp_path / "ds", episodes=1, length=4, cameras=())
    data = tmp_path / "ds" / "data" / "chunk-000" / "file-000.parquet"
    table = pq.read_table(data)
    imgs = np.random.default_rng(0).integers(0, 256, (4, 6, 10, 3), dtype=np.uint8)
    cells = []
    for img in imgs:
        buf = io.BytesIO()
        Image.fromarray(img).save(buf, format="PNG")
        cells.append({"bytes": buf.getvalue(), "path": None})
    col = pa.array(cells, pa.struct([("bytes", pa.binary()), ("path", pa.string())]))
    pq.write_table(table.append_column("observation.image", col), data)
    info_path = tmp_path / "ds" / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"]["observation.image"] = {"dtype": "image", "shape": [6, 10, 3],
                                             "names": ["height", "width", "channel"]}
    info_path.write_text(json.dumps(info))
    ds = open_dataset(written)
    item = ds[2]
    assert item["observation.image"].dtype == torch.float32
    np.testing.assert_array_equal(item["observation.image"].numpy(), imgs[2].transpose(2, 0, 1) / np.float32(255))
    assert "observation.image" not in ds.get_frames(0, [1])  # not numeric: only when asked by name
    assert ds.get_frames(0, [1], keys=["observation.image"])["observation.image"][0]["bytes"] == cells[1]["bytes"]


def test_av1_writer_round_trip(tmp_path):
    """lerobot's own codec (libsvtav1) when this PyAV build has it."""
    from gala_exp.lerobot.video import available_codecs

    if "av1" not in available_codecs():
        pytest.skip("no AV1 encoder in this PyAV build")
    ds_w = make_droid_v30(tmp_path / "ds", episodes=2, length=12, image_hw=(32, 48), video_codec="av1",
                          cameras=DROID_CAMERAS[:2])
    ds = open_dataset(ds_w)
    assert ds.features[DROID_CAMERAS[0]]["info"]["video.codec"] == "av1"
    v = ds.get_video_frames(1, np.arange(ds.episodes[1].length), DROID_CAMERAS[1]).astype(int)
    err = np.abs(v - ds_w.episodes[1]["videos"][DROID_CAMERAS[1]])
    assert err.mean() < 2 * CODEC_MEAN_TOL
    shutil.rmtree(tmp_path / "ds")


@pytest.mark.parametrize("seed", range(5))
def test_image_stats_from_histograms_equal_numpys_float_reductions(seed):
    """The episode statistics of uint8 video frames, from per-channel histograms: min, max and the quantiles equal
    numpy's ``np.quantile`` (linear) of the same sampled pixels / 255, the mean and std the exact ones (integer
    sums; numpy's float64 reductions over ~10^6 values are off by ~1e-11) — on frames with few levels (many
    ties), full-range noise and a constant channel, and on an episode long enough to be sub-sampled."""
    from gala_exp.lerobot.stats import QUANTILES, _image_sample_indices, compute_episode_stats

    rng = np.random.default_rng(seed)
    for T, H, W in ((7, 9, 11), (150, 40, 330)):
        frames = rng.integers(0, 256, (T, H, W, 3), dtype=np.uint8)
        frames[..., 1] = rng.integers(100, 104, (T, H, W))  # four levels: ties everywhere
        frames[..., 2] = 77  # constant
        got = compute_episode_stats({"cam": frames}, {"cam": {"dtype": "video"}})["cam"]
        img = frames[_image_sample_indices(T)]
        stride = max(1, max(H, W) // 150) if max(H, W) > 300 else 1
        x = img[:, ::stride, ::stride].reshape(-1, 3).astype(np.int64)
        v, n = x / 255.0, len(x)
        s1, s2 = x.sum(0), (x * x).sum(0)  # exact
        mean = s1 / n / 255.0
        std = np.sqrt(np.maximum(s2 * n - s1 * s1, 0) / n ** 2) / 255.0  # exact integer variance, then sqrt
        want = {"min": v.min(0), "max": v.max(0), "mean": mean, "std": std,
                **{q: np.quantile(v, p, axis=0) for q, p in QUANTILES.items()}}
        for k, w in want.items():
            np.testing.assert_allclose(got[k].reshape(3), w, rtol=1e-12, atol=1e-15, err_msg=k)
        assert got["count"].tolist() == [T]
