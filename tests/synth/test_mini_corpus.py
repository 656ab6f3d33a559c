"""The embedded mini corpus (gala_exp.synth.mini): schema, determinism, completeness, vision == geometry.

Fast tests share one tiny corpus (4 episodes per source, 96x96). References are independent of the builder: the
LeRobot reader, the GR00T reference modality.json, the embodiment registry's own forward kinematics, MuJoCo's
camera model (`cam_xpos`/`cam_xmat`/`cam_fovy`) and the procedural hand's own FK. The slow test builds the default
scale and checks the budget claims (`pytest -m slow tests/data/test_mini_corpus.py`).
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from gala_exp.lerobot.hands import HandSidecar
from gala_exp.lerobot import open_dataset
from gala_exp.synth.mini import corpus as B

CAMERAS = {
    "human": ["observation.images.ego_view"],
    "robotiq": ["observation.images.exterior_1_left", "observation.images.wrist_left"],
    "gr1": ["observation.images.ego_view"],
    "inspire": ["observation.images.front"],
}
FORMATS = {"human": "v3.0", "robotiq": "v3.0", "gr1": "v2.0", "inspire": "v3.0"}
STATE = {"robotiq": (8, "float32"), "gr1": (44, "float64"), "inspire": (21, "float32")}


@pytest.fixture(scope="module")
def tiny(tiny_data_dir) -> Path:
    """The session's tiny corpus (tests/conftest.py), shared with the stage-1 tests: built once per run."""
    root = tiny_data_dir / "mini"
    paths = B.ensure_corpus(root, seed=0, scale="tiny", progress=False)  # complete already: reused as is
    assert paths == {n: root / n for n in B.SOURCES}
    return root


def _all_columns(root: Path) -> dict[str, np.ndarray]:
    """Every numeric column of every episode, concatenated, keyed by name."""
    ds = open_dataset(root, video_keys=[])
    cols: dict[str, list] = {}
    for ep in ds.episodes:
        for k, v in ds.get_frames(ep.episode_index, np.arange(ep.length)).items():
            cols.setdefault(k, []).append(np.asarray(v))
    return {k: np.concatenate(v) for k, v in cols.items()}


def _all_frames(root: Path, key: str) -> np.ndarray:
    ds = open_dataset(root)
    return np.concatenate([ds.get_video_frames(ep.episode_index, np.arange(ep.length), key) for ep in ds.episodes])


# ---------------------------------------------------------------------------------------------------------------
# Schema
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", B.SOURCES)
def test_source_schema(tiny, name):
    spec = B.SCALES["tiny"][name]
    ds = open_dataset(tiny / name)
    assert ds.version == FORMATS[name]
    assert ds.fps == B.FPS[name]
    assert ds.num_episodes == spec.episodes
    assert all(spec.frames[0] <= ep.length <= spec.frames[1] for ep in ds.episodes)
    assert sorted(ds.all_video_keys) == sorted(CAMERAS[name])
    h, w = spec.image
    for key in CAMERAS[name]:
        assert ds.features[key]["shape"] == [h, w, 3]
        frames = ds.get_video_frames(0, [0, ds.episodes[0].length - 1], key)
        assert frames.shape == (2, h, w, 3) and frames.dtype == np.uint8
        assert frames.std() > 5.0  # a real render, not a blank frame
    item = ds[0]
    assert isinstance(item["task"], str) and item["task"]
    if name == "human":
        assert "observation.state" not in ds.features and "action" not in ds.features
        return
    dim, dtype = STATE[name]
    for k in ("observation.state", "action"):
        assert ds.features[k]["shape"] == [dim] and ds.features[k]["dtype"] == dtype
    cols = _all_columns(tiny / name)
    assert cols["observation.state"].dtype == np.dtype(dtype) and cols["observation.state"].shape[1] == dim
    assert np.isfinite(cols["observation.state"]).all() and np.isfinite(cols["action"]).all()
    # action = the next frame's state within each episode
    ds_e = open_dataset(tiny / name, video_keys=[])
    ep = ds_e.get_frames(0, np.arange(ds_e.episodes[0].length))
    np.testing.assert_array_equal(ep["action"][:-1], ep["observation.state"][1:])


def test_robotiq_state_layout(tiny):
    cols = _all_columns(tiny / "robotiq")
    g = cols["observation.state"][:, 7]
    assert g.min() >= 0.0 and g.max() <= 1.0


def test_gr1_groot_layout(tiny, reference):
    ds = open_dataset(tiny / "gr1")
    ref = json.loads((reference / "gr1_tabletop_v2.0_meta" / "modality.json").read_text())
    assert ds.modality["state"] == ref["state"] and ds.modality["action"] == ref["action"]
    assert ds.modality["video"] == ref["video"] and set(ds.modality["annotation"]) == set(ref["annotation"])
    cols = _all_columns(tiny / "gr1")
    state = cols["observation.state"]
    fixed = np.r_[13:22, 35:44]  # legs, neck, waist: held at zero
    assert np.all(state[:, fixed] == 0.0)
    assert np.ptp(state[:, 0:7], axis=0).max() > 0.1 and np.ptp(state[:, 29:35], axis=0).max() > 0.1
    # annotation columns index tasks.jsonl: the instruction (== task_index) and "valid"
    tasks = ds.tasks
    np.testing.assert_array_equal(cols["annotation.human.action.task_description"], cols["task_index"])
    assert {tasks[int(i)] for i in np.unique(cols["annotation.human.validity"])} == {"valid"}
    assert "frame_index" not in ds.features  # GR00T's v2.0 schema has none


def test_inspire_state_layout(tiny):
    from gala_exp import embodiments
    from gala_exp.embodiments.inspire import wrist_pose

    emb = embodiments.get("inspire")
    ds = open_dataset(tiny / "inspire", video_keys=[])
    assert ds.features["observation.state"]["names"][9:] == emb.end_effector("right").joint_names
    state = torch.from_numpy(_all_columns(tiny / "inspire")["observation.state"].astype(np.float64))
    R, _ = wrist_pose(state)["right"]
    # the stored 6-d rotation is (close to) two orthonormal columns already
    r6 = state[:, 3:9]
    np.testing.assert_allclose(r6.reshape(-1, 2, 3).norm(dim=-1).numpy(), 1.0, atol=1e-5)
    np.testing.assert_allclose((r6[:, :3] * r6[:, 3:]).sum(-1).numpy(), 0.0, atol=1e-5)
    assert torch.allclose(torch.linalg.det(R), torch.ones(len(R), dtype=R.dtype), atol=1e-6)
    q = emb.state_to_joints(state)["right"]
    lim = emb.end_effector("right").joint_limits.double()
    assert bool((q >= lim[:, 0] - 1e-6).all() and (q <= lim[:, 1] + 1e-6).all())


def test_human_sidecar(tiny):
    from gala_exp.embodiments.procedural_hand import ProceduralHand

    ds = open_dataset(tiny / "human")
    side = HandSidecar(tiny / "human")
    assert side.frame == "camera"
    hand = ProceduralHand("right")
    np.testing.assert_array_equal(side.faces, hand.faces)
    pose = np.load(tiny / "human" / B.HUMAN_POSE_FILE)
    for ep in ds.episodes:
        h = side.episode(ep.episode_index)
        t = ep.length
        assert h["vertices"].shape == (t, 2, hand.num_vertices, 3)
        assert h["keypoints"].shape == (t, 2, 21, 3) and h["valid"].shape == (t, 2)
        assert np.all(h["keypoints"][~h["valid"]] == 0) and np.all(h["vertices"][~h["valid"]] == 0)
        kp, valid = h["keypoints"], h["valid"]
        assert (kp[valid][..., 2] > 0).all()  # camera frame (OpenCV): in front of the camera
        # keypoints are the procedural hand's FK of the recorded pose, moved into the camera frame: the distances
        # between keypoints do not depend on the frame, so compare them with FK in the world frame.
        q = pose[f"episode_{ep.episode_index:06d}/joints"]
        wp = pose[f"episode_{ep.episode_index:06d}/wrist_pose"]
        for s, name in enumerate(("left", "right")):
            fk = ProceduralHand(name).keypoints(q[:, s].astype(np.float64), (wp[:, s, :3], wp[:, s, 3:]))
            v = valid[:, s]
            d_store = np.linalg.norm(kp[v, s, :, None] - kp[v, s, None], axis=-1)
            d_fk = np.linalg.norm(fk[v, :, None] - fk[v, None], axis=-1)
            np.testing.assert_allclose(d_store, d_fk, atol=2e-5)


# ---------------------------------------------------------------------------------------------------------------
# Vision and geometry agree
# ---------------------------------------------------------------------------------------------------------------


def _on_robot(frame: np.ndarray, background: np.ndarray, uv: np.ndarray, thr: float = 30.0) -> np.ndarray:
    """(N,) bool: the stored frame differs from the scenery-only render somewhere in the 3x3 pixels around uv."""
    h, w = frame.shape[:2]
    out = np.zeros(len(uv), dtype=bool)
    diff = np.abs(frame.astype(np.int16) - background.astype(np.int16)).max(axis=-1)
    for i, (u, v) in enumerate(np.floor(uv).astype(int)):
        if 0 <= u < w and 0 <= v < h:
            out[i] = diff[max(v - 1, 0):v + 2, max(u - 1, 0):u + 2].max() > thr
    return out


def _project(K: np.ndarray, T_cam_world: np.ndarray, p: np.ndarray) -> np.ndarray:
    cam = p @ T_cam_world[:3, :3].T + T_cam_world[:3, 3]
    uvw = cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def _mujoco_camera(scene, key):
    """K and world->camera (OpenCV) straight from MuJoCo's camera data (not from the scene helpers)."""
    m, d = scene.model, scene.data
    cam = m.camera(scene.cameras[key])
    f = 0.5 * scene.height / np.tan(np.radians(cam.fovy[0]) / 2)
    K = np.array([[f, 0, scene.width / 2], [0, f, scene.height / 2], [0, 0, 1]])
    R = d.cam_xmat[cam.id].reshape(3, 3) @ np.diag([1, -1, -1])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R.T, -R.T @ d.cam_xpos[cam.id]
    return K, T


@pytest.mark.parametrize("name", ["robotiq", "gr1", "inspire"])
def test_vision_matches_registry_geometry(tiny, name):
    """End-effector link origins computed by the registry from the stored state land on the robot in the video."""
    from gala_exp import embodiments
    from gala_exp.synth.mini import scenes

    emb = embodiments.get({"robotiq": "robotiq_2f85", "gr1": "gr1_fourier", "inspire": "inspire"}[name])
    ds = open_dataset(tiny / name)
    key = CAMERAS[name][0]
    ep = ds.episodes[1]
    idx = np.array([0, ep.length // 2, ep.length - 1])
    state = ds.get_frames(ep.episode_index, idx)["observation.state"].astype(np.float64)
    frames = ds.get_video_frames(ep.episode_index, idx, key)
    joints = emb.state_to_joints(torch.from_numpy(state))
    scene = scenes.SCENE_BUILDERS[name](tuple(B.SCALES["tiny"][name].image))
    hits, misses = [], []
    try:
        for i in range(len(idx)):
            # The root pose: the inspire state holds it; the arms' comes from MuJoCo's FK of the stored arm joints.
            if name == "inspire":
                from gala_exp.embodiments.inspire import wrist_pose

                R, p = (x[i].numpy() for x in wrist_pose(torch.from_numpy(state))["right"])
                roots = {"right": (p, R)}
            else:
                arms = {"robotiq": {"arm": state[i, :7]},
                        "gr1": {"left_arm": state[i, 0:7], "right_arm": state[i, 22:29]}}[name]
                for role, q in arms.items():
                    scene.set_joints(role, q)
                scene.forward()
                roots = {s: scene.body_pose(scene.roots[s]) for s in joints}  # (position, rotation)
            scene.forward()
            background = scene.render(key, scenery_only=True)
            for side, q in joints.items():
                T = emb.end_effector(side).link_transforms(q[i:i + 1].float())[0].double().numpy()
                p0, R0 = roots[side]
                origins = T[:, :3, 3] @ R0.T + p0  # link origins in the world
                K, Tcw = _mujoco_camera(scene, key)
                uv = _project(K, Tcw, origins)
                hits.append(_on_robot(frames[i], background, uv))
                # control: the same points 25 cm to the side mostly land on the background
                misses.append(_on_robot(frames[i], background, _project(K, Tcw, origins + [0.0, 0.25, 0.0])))
    finally:
        scene.close()
    hits, misses = np.concatenate(hits), np.concatenate(misses)
    assert hits.mean() >= 0.9, f"only {hits.mean():.0%} of the link origins fall on the robot"
    assert misses.mean() <= 0.5, f"control: {misses.mean():.0%} of shifted points also hit non-background"


def test_human_keypoints_on_hands(tiny):
    """The sidecar's camera-frame keypoints, projected with MuJoCo's camera, fall on the rendered hands."""
    from gala_exp.synth.mini import scenes

    ds = open_dataset(tiny / "human")
    key = CAMERAS["human"][0]
    side = HandSidecar(tiny / "human")
    scene = scenes.human_scene(tuple(B.SCALES["tiny"]["human"].image))
    try:
        for s in ("left", "right"):  # move the hands away: the background alone
            scene.set_free(s, (5.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        scene.forward()
        background = scene.render(key, scenery_only=True)
        K, _ = _mujoco_camera(scene, key)
    finally:
        scene.close()
    hits = []
    for ep in ds.episodes:
        h = side.episode(ep.episode_index)
        idx = np.flatnonzero(h["valid"].all(axis=1))[:: max(1, ep.length // 4)]
        frames = ds.get_video_frames(ep.episode_index, idx, key)
        for f, t in zip(frames, idx):
            for s in range(2):
                uvw = h["keypoints"][t, s].astype(np.float64) @ K.T  # already in the (OpenCV) camera frame
                hits.append(_on_robot(f, background, uvw[:, :2] / uvw[:, 2:3]))
    hits = np.concatenate(hits)
    assert len(hits) >= 21 * 4 and hits.mean() >= 0.85, f"{hits.mean():.0%} of keypoints on the hands"


# ---------------------------------------------------------------------------------------------------------------
# Determinism and completeness
# ---------------------------------------------------------------------------------------------------------------


def _same_video(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal up to libx264's own run-to-run noise.

    The rendered frames are bit-identical (MuJoCo + llvmpipe are deterministic); libx264 with automatic threading
    is not: measured here, 20 encodings of the same frames gave 2-4 different files, differing in ~1% of pixels
    by a few levels (max ~50). `thread_count = 1` makes it reproducible, but that lives in gala_exp.lerobot.video.
    """
    d = np.abs(a.astype(np.int16) - b.astype(np.int16))
    return a.shape == b.shape and d.mean() < 0.5 and (d > 16).mean() < 0.005


def test_same_seed_identical_other_seed_differs(tiny, tmp_path):
    again = tmp_path / "again"
    B.build_corpus(again, seed=0, scale="tiny", workers=2, progress=False)
    for name in B.SOURCES:
        a, b = _all_columns(tiny / name), _all_columns(again / name)
        assert a.keys() == b.keys()
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{name}/{k}")
        for key in CAMERAS[name]:
            assert _same_video(_all_frames(tiny / name, key), _all_frames(again / name, key)), f"{name}/{key}"
    ha, hb = HandSidecar(tiny / "human"), HandSidecar(again / "human")
    for ep in range(B.SCALES["tiny"]["human"].episodes):
        for k, v in ha.episode(ep).items():
            np.testing.assert_array_equal(v, hb.episode(ep)[k])
    other = tmp_path / "other"
    B.build_corpus(other, seed=1, scale="tiny", workers=0, progress=False, sources=["inspire"])
    s0 = _all_columns(tiny / "inspire")["observation.state"]
    s1 = _all_columns(other / "inspire")["observation.state"]
    assert s0.shape != s1.shape or not np.allclose(s0, s1)
    f0, f1 = (_all_frames(r / "inspire", CAMERAS["inspire"][0]) for r in (tiny, other))
    n = min(len(f0), len(f1))
    assert not _same_video(f0[:n], f1[:n])
    assert B.load_manifest(other) is None  # a corpus with one source is not complete


def _mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}


def test_ensure_reuses_complete_corpus(tiny):
    before = _mtimes(tiny)
    manifest = B.load_manifest(tiny)
    assert manifest["seed"] == 0 and manifest["scale"] == "tiny" and manifest["corpus_version"] == B.CORPUS_VERSION
    B.ensure_corpus(tiny, seed=0, scale="tiny", progress=False)
    assert _mtimes(tiny) == before  # nothing rewritten
    assert (tiny / "contact_sheet.png").stat().st_size > 0


def test_ensure_rebuilds_partial_corpus(tiny, tmp_path):
    root = tmp_path / "mini"
    shutil.copytree(tiny, root)
    (root / B.MANIFEST).unlink()
    (root / "inspire" / B.SOURCE_MARKER).unlink()  # inspire was interrupted before it was complete...
    for f in (root / "inspire" / "videos").rglob("*.mp4"):
        f.write_bytes(f.read_bytes()[:100])  # ... and left truncated files behind
    (root / ".building-gr1-12345").mkdir()  # a crashed build's leftovers
    kept = {n: (root / n / B.SOURCE_MARKER).stat().st_mtime_ns for n in ("human", "robotiq", "gr1")}
    B.ensure_corpus(root, seed=0, scale="tiny", progress=False)
    assert B.load_manifest(root)["built_sources"] == ["inspire"]
    assert {n: (root / n / B.SOURCE_MARKER).stat().st_mtime_ns for n in kept} == kept
    assert not list(root.glob(".building-*"))
    np.testing.assert_array_equal(_all_columns(root / "inspire")["observation.state"],  # rebuilt identically
                                  _all_columns(tiny / "inspire")["observation.state"])
    assert _same_video(_all_frames(root / "inspire", CAMERAS["inspire"][0]),
                       _all_frames(tiny / "inspire", CAMERAS["inspire"][0]))
    # a manifest for another seed is not taken as this corpus
    with pytest.raises(ValueError):
        B.ensure_corpus(root, seed=0, scale="huge", progress=False)
    manifest = json.loads((root / B.MANIFEST).read_text())
    manifest["seed"] = 7
    (root / B.MANIFEST).write_text(json.dumps(manifest))
    assert not B._manifest_ok(B.load_manifest(root), 0, "tiny")


def test_make_mini_task_config(tiny):
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    conf = Path(__file__).resolve().parents[2] / "conf"
    exp = (conf / "experiment" / "make_mini.yaml").read_text()
    assert exp.startswith("# @package _global_") and "override /task: make_mini" in exp
    assert OmegaConf.load(conf / "experiment" / "make_mini.yaml").task_name == "make_mini"
    cfg = OmegaConf.create({"paths": {"data_dir": str(tiny.parent)}, "seed": 0,
                            "task": OmegaConf.load(conf / "task" / "make_mini.yaml")})
    cfg.task.scale = "tiny"
    task = instantiate(cfg.task)
    metrics = task(cfg)
    for name in B.SOURCES:
        assert metrics[f"{name}/episodes"] == B.SCALES["tiny"][name].episodes
        assert metrics[f"{name}/frames"] > 0 and metrics[f"{name}/tasks"] >= 4 and metrics[f"{name}/MB"] > 0
        assert metrics[f"{name}/seconds"] > 0 and metrics[f"{name}/built"] == 0  # reused, not rebuilt
    assert metrics["total/episodes"] == sum(s.episodes for s in B.SCALES["tiny"].values())


def test_bad_arguments():
    with pytest.raises(ValueError, match="scale"):
        B.build_corpus("/nonexistent/never", scale="huge")
    with pytest.raises(KeyError, match="sources"):
        B.build_corpus("/nonexistent/never", scale="tiny", sources=["xhand"])
    with pytest.raises(ValueError, match="seed"):
        B.build_corpus("/nonexistent/never", scale="tiny", seed=-1)


# ---------------------------------------------------------------------------------------------------------------
# Default scale: the budgets' content claims
# ---------------------------------------------------------------------------------------------------------------


def _coverage(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(D,) fraction of [lo, hi] that the observed values (N, D) span."""
    return (values.max(0) - values.min(0)) / (hi - lo)


@pytest.mark.slow
def test_default_scale_budgets(tmp_path):
    from gala_exp import embodiments
    from gala_exp.data.episodes import EpisodeTable
    from gala_exp.embodiments.procedural_hand import ProceduralHand
    from gala_exp.data.pairs import PairIndex
    from gala_exp.data.splits import probe_split
    from gala_exp.embodiments.fourier import ACTUATED_TO_JOINT

    root = tmp_path / "mini"
    t0 = time.time()
    B.ensure_corpus(root, seed=0, scale="default", progress=False, workers=2)
    seconds = time.time() - t0
    manifest = B.load_manifest(root)
    size_mb = sum(f.stat().st_size for f in root.rglob("*") if f.is_file()) / 2**20
    print(f"\nmini corpus: {seconds:.0f} s, {size_mb:.1f} MB")
    for name, s in manifest["sources"].items():
        print(f"  {name}: {s['episodes']} episodes, {s['frames']} frames, {s['tasks']} tasks, "
              f"{s['bytes'] / 2**20:.1f} MB, {s['seconds']:.0f} s")
    assert size_mb <= 100.0
    for name in B.SOURCES:
        ds = open_dataset(root / name)
        assert ds.num_episodes >= 32 and len({ep.tasks[0] for ep in ds.episodes}) >= 4
        for key in ds.all_video_keys:
            h, w, _ = ds.features[key]["shape"]
            assert h >= 96 and w >= 96

    # every joint the geometry uses sweeps >= 70% of the range the stored state can reach
    state = _all_columns(root / "robotiq")["observation.state"].astype(np.float64)
    assert _coverage(state[:, 7:8], np.zeros(1), np.ones(1))[0] >= 0.7
    emb = embodiments.get("robotiq_2f85")
    q = emb.state_to_joints(torch.from_numpy(state))["right"].numpy()
    ends = emb.state_to_joints(torch.tensor([[0.0] * 7 + [0.0], [0.0] * 7 + [1.0]], dtype=torch.float64))["right"]
    lo, hi = ends.min(0).values.numpy(), ends.max(0).values.numpy()
    assert (_coverage(q, lo, hi) >= 0.7).all()

    state = _all_columns(root / "gr1")["observation.state"]
    emb = embodiments.get("gr1_fourier")
    joints = emb.state_to_joints(torch.from_numpy(state))
    amap = np.array(ACTUATED_TO_JOINT)
    for side, sl in (("left", slice(7, 13)), ("right", slice(29, 35))):
        lim = emb.end_effector(side).joint_limits.double().numpy()
        a_lo = np.array([lim[amap == a, 0].max() for a in range(6)])
        a_hi = np.array([lim[amap == a, 1].min() for a in range(6)])
        assert (_coverage(state[:, sl], a_lo, a_hi) >= 0.7).all(), side
        reach_lo, reach_hi = np.maximum(lim[:, 0], a_lo[amap]), np.minimum(lim[:, 1], a_hi[amap])
        assert (_coverage(joints[side].numpy(), reach_lo, reach_hi) >= 0.7).all(), side

    state = _all_columns(root / "inspire")["observation.state"].astype(np.float64)
    lim = embodiments.get("inspire").end_effector("right").joint_limits.double().numpy()
    assert (_coverage(state[:, 9:], lim[:, 0], lim[:, 1]) >= 0.7).all()

    pose = np.load(root / "human" / B.HUMAN_POSE_FILE)
    q = np.concatenate([pose[k] for k in pose.files if k.endswith("/joints")])  # (N, 2, 20)
    for s, side in enumerate(("left", "right")):
        lim = ProceduralHand(side).joint_limits
        assert (_coverage(q[:, s], lim[:, 0], lim[:, 1]) >= 0.7).all(), side

    # the probe: >= 400 test pairs under App. B's episode-level proportions, k = round(0.8 s * fps)
    ds = open_dataset(root / "inspire", video_keys=[])
    table = EpisodeTable.from_task_lists("inspire", fps=ds.fps, lengths=[ep.length for ep in ds.episodes],
                                         tasks=[list(ep.tasks) for ep in ds.episodes])
    split = probe_split(table, goal_offset_s=0.8, seed=42)
    test_pairs = len(PairIndex(table, 0.8, episodes=split["test"]))
    print(f"  inspire probe pairs: test {test_pairs}, total {len(PairIndex(table, 0.8))}")
    assert test_pairs >= 400


def test_manifest_mismatch_names_what_differs(tiny):
    manifest = B.load_manifest(tiny)
    scale, seed = manifest["scale"], manifest["seed"]
    assert B.manifest_mismatch(manifest, seed, scale) is None  # the corpus asked for
    assert B.manifest_mismatch(None, seed, scale) is None  # nothing there to replace
    other = "default" if scale != "default" else "tiny"
    assert B.manifest_mismatch(manifest, seed, other) == f"scale {scale!r} (wanted {other!r})"
    both = B.manifest_mismatch(manifest, seed + 1, other)
    assert both == f"scale {scale!r} (wanted {other!r}), seed {seed!r} (wanted {seed + 1!r})"
    old = {**manifest, "corpus_version": "0"}
    assert B.manifest_mismatch(old, seed, scale) == f"corpus_version '0' (wanted {B.CORPUS_VERSION!r})"


def test_ensure_warns_before_replacing_another_corpus(tiny, monkeypatch, caplog):
    manifest = B.load_manifest(tiny)
    other = "default" if manifest["scale"] != "default" else "tiny"

    def stop(*args, **kwargs):
        raise RuntimeError("build_corpus reached")

    monkeypatch.setattr(B, "build_corpus", stop)  # nothing is rebuilt: the fixture corpus stays as it is
    with caplog.at_level(logging.WARNING, logger=B.__name__), pytest.raises(RuntimeError, match="reached"):
        B.ensure_corpus(tiny, seed=manifest["seed"], scale=other)
    (record,) = [r for r in caplog.records if "REPLACING" in r.getMessage()]
    assert record.levelno == logging.WARNING
    assert f"data.mini_scale={manifest['scale']}" in record.getMessage()


@pytest.mark.parametrize("workers", [1, 2, 3, 4])
def test_schedule_balances_the_sources_as_well_as_brute_force(workers):
    """The greedy split (longest first, to the lightest group) of the default corpus reaches the makespan of the best
    of every assignment of sources to workers (brute force), and each source is built exactly once."""
    import itertools

    specs = B.SCALES["default"]
    cost = B._costs(B.SOURCES, specs)
    groups = B._schedule(list(B.SOURCES), specs, workers)
    assert sorted(n for g in groups for n in g) == sorted(B.SOURCES) and len(groups) <= workers
    makespan = max(sum(cost[n] for n in g) for g in groups)
    best = min(max(sum(cost[n] for n, w in zip(B.SOURCES, assign) if w == k) for k in range(workers))
               for assign in itertools.product(range(workers), repeat=len(B.SOURCES)))
    assert makespan == pytest.approx(best)


def test_one_cpu_pins_the_worker_and_runs_torch_on_one_thread_then_restores_both():
    import os

    before_threads = torch.get_num_threads()
    getter = getattr(os, "sched_getaffinity", None)
    before_cpus = getter(0) if getter is not None else None
    with B._one_cpu(1):
        assert torch.get_num_threads() == 1
        if before_cpus is not None:
            assert os.sched_getaffinity(0) == {sorted(before_cpus)[1 % len(before_cpus)]}
    assert torch.get_num_threads() == before_threads
    if before_cpus is not None:
        assert os.sched_getaffinity(0) == before_cpus
    with B._one_cpu(None):  # in-process: untouched
        assert torch.get_num_threads() == before_threads
