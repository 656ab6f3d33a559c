"""GalaDataModule: the docs/design.md §3 batch contract, checked against independent references.

- robot clouds: the registry's `EndEffector.point_cloud` of the joints of the *written* state (fixture arrays, not
  the reader), rotated by the canonical rotation and scaled;
- human clouds: distance (trimesh) to the sidecar mesh canonicalised by a numpy eq. 16 written here;
- motion targets: numpy + scipy `Rotation` on the written state;
- augmentation: a least-squares similarity fit between augmented and plain clouds;
- splits: set arithmetic on episode ids; errors: each bad input.
Sources: the shared factories (GR1 v2.0, DROID v3.0, human v3.0 + sidecar) plus a full-pose Inspire v3.0 written here.
"""

from __future__ import annotations

import json

from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
from omegaconf import OmegaConf
from scipy.spatial.transform import Rotation

from gala_exp.synth.sample_datasets import make_droid_v30, make_gr1_v20, make_human_v30, smooth_video
from gala_exp import embodiments
from gala_exp.batch import BATCH_KEYS, ID_KEYS, SAMPLE_KEYS, SIDES
from gala_exp.data.datamodule import GalaDataModule
from gala_exp.lerobot.hands import HandSidecar
from gala_exp.lerobot import LeRobotWriter
from gala_exp.geometry.augment import PairAugment

CONF = Path(__file__).resolve().parents[2] / "conf" / "data"
SCALE = 10.0
OFFSET_S = 0.5  # k = 10 at 20 fps, 8 at 15 fps, 15 at 30 fps
HUMAN_KP = [0, 1, 5, 9, 13, 17, 4, 8, 12, 16, 20]


# ------------------------------------------------------------------------------------------------------ fixtures
def make_inspire_v30(root: Path, episodes: int = 4, length: int = 30, seed: int = 0):
    """Full-pose Inspire right hand, 21-d float32 state [p 3 | R[:,0], R[:,1] | 12 fingers], 20 fps, one camera."""
    rng = np.random.default_rng(seed)
    names = ["x", "y", "z"] + [f"r6_{i}" for i in range(6)] + [f"finger_{i}" for i in range(12)]
    feats = {"observation.images.front": {"dtype": "video", "shape": [32, 32, 3], "names": ["height", "width",
                                                                                            "channel"]},
             "observation.state": {"dtype": "float32", "shape": [21], "names": names},
             "action": {"dtype": "float32", "shape": [21], "names": names}}
    states = []
    with LeRobotWriter.create(root, fps=20, features=feats, robot_type="inspire", show_progress=False) as w:
        for e in range(episodes):
            t = np.arange(length)[:, None]
            pos = 0.1 * np.sin(0.2 * t + rng.uniform(0, 6, 3))
            rv = 0.6 * np.sin(0.15 * t + rng.uniform(0, 6, 3))
            R = Rotation.from_rotvec(rv).as_matrix()
            fingers = 0.2 + 0.6 * (0.5 + 0.5 * np.sin(0.3 * t + rng.uniform(0, 6, 12)))
            state = np.concatenate([pos, R[:, :, 0], R[:, :, 1], fingers], 1).astype(np.float32)
            w.add_episode({"observation.state": state, "action": state},
                          {"observation.images.front": smooth_video(length, (32, 32), 0, e)},
                          task=f"inspire task {e % 2}")
            states.append(state)
    return states


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("dm_corpus")
    return {
        "gr1": make_gr1_v20(root / "gr1", episodes=4, length=30),
        "droid": make_droid_v30(root / "droid", episodes=4, length=24),
        "human": make_human_v30(root / "human", episodes=4, length=30),
        "inspire": (root / "inspire", make_inspire_v30(root / "inspire")),
    }


def source_cfg(corpus, names=("gr1", "droid", "human", "inspire")) -> dict:
    table = {
        "gr1": {"embodiment": "gr1_fourier", "root": str(corpus["gr1"].root), "cameras": {"ego_view": 0}},
        "droid": {"embodiment": "robotiq_2f85", "root": str(corpus["droid"].root),
                  "cameras": {"observation.images.exterior_1_left": 0, "observation.images.wrist_left": 1}},
        "human": {"embodiment": "human_hand", "root": str(corpus["human"].root),
                  "cameras": {"observation.images.ego": 1}},
        "inspire": {"embodiment": "inspire", "root": str(corpus["inspire"][0]),
                    "cameras": {"observation.images.front": 0}},
    }
    return {n: table[n] for n in names}


def make_dm(corpus, names=("gr1", "droid", "human", "inspire"), **kw) -> GalaDataModule:
    args = dict(num_views=2, image_size=(24, 32), num_points=256, batch_size=16, num_workers=0, goal_offset_s=OFFSET_S,
                min_val_episodes=1, augment=None, point_scale=SCALE, seed=0)
    args.update(kw)
    return GalaDataModule(source_cfg(corpus, names), **args)


@pytest.fixture(scope="module")
def dm(corpus):
    d = make_dm(corpus, augment=PairAugment(), keypoint_frame="start")  # the whole contract (METIS' keys too)
    d.setup()
    return d


def raw_batches(dm, split="train", n=2):
    loader = dm.train_dataloader() if split == "train" else dm.val_dataloader()
    out = []
    for b in loader:
        out.append(b)
        if len(out) == n:
            break
    return out


def clone(batch):
    return {k: (v.clone() if isinstance(v, torch.Tensor) else list(v)) for k, v in batch.items()}


def state_of(corpus, name, episode, frame):
    if name == "inspire":
        return corpus["inspire"][1][episode][frame]
    return corpus[name].episodes[episode]["frames"]["observation.state"][frame]


def goal_k(dm, dataset_id):
    return dm.indices["train"][dataset_id].k


def cdist(a, b):
    """Exact pairwise distances (torch.cdist's matmul shortcut loses ~1e-4 in float32)."""
    return torch.cdist(a.double(), b.double(), compute_mode="donot_use_mm_for_euclid_dist")


def surface_distance(vertices, faces, points):
    """(P,) distance of each point to the triangle mesh, by trimesh's exact point-triangle projection against every
    face (brute force: no spatial index, which would need rtree)."""
    tri = vertices[faces]  # (F, 3, 3)
    F, P = len(tri), len(points)
    closest = trimesh.triangles.closest_point(np.repeat(tri[None], P, 0).reshape(-1, 3, 3),
                                              np.repeat(points, F, 0))
    return np.linalg.norm(closest - np.repeat(points, F, 0), axis=1).reshape(P, F).min(axis=1)


def palm_frame_np(kp):
    """eq. 15-16 in numpy: columns x, y, z of R and the wrist."""
    n = lambda v: v / np.linalg.norm(v)  # noqa: E731
    w = kp[0]
    y_t = n(kp[[5, 9, 13, 17]].mean(0) - w)
    x_t = n(kp[5] - kp[17])
    z = n(np.cross(x_t, y_t))
    x = n(np.cross(y_t, z))
    y = n(np.cross(z, x))
    return np.stack([x, y, z], 1), w


# ------------------------------------------------------------------------------------------------------ contract
def test_batch_contract_keys_shapes_dtypes(dm):
    raw = raw_batches(dm, n=1)[0]
    assert list(raw) == list(SAMPLE_KEYS)  # the collated CPU batch: gala_exp.batch.SampleBatch
    b = dm.make_geometry(raw, train=True)
    assert list(b) == list(BATCH_KEYS)  # the contract: gala_exp.batch.Batch
    B, N, K = 16, 256, 11
    expect = {
        "image": ((B, 2, 2, 3, 24, 32), torch.uint8), "image_mask": ((B, 2), torch.bool),
        "points": ((B, 2, 2, N, 3), torch.float32), "points_mask": ((B, 2, 2), torch.bool),
        "keypoints": ((B, 2, 2, K, 3), torch.float32), "keypoints_mask": ((B, 2, 2), torch.bool),
        "keypoints_slot_mask": ((B, 2, 2, K), torch.bool),
        "keypoints_in_start": ((B, 2, 2, K, 3), torch.float32), "keypoints_in_start_slot_mask": ((B, 2, 2, K), torch.bool),
        "native": ((B, 2, 2, 12), torch.float32), "native_mask": ((B, 2, 2), torch.bool),
        "state": ((B, 44), torch.float32), "state_mask": ((B, 44), torch.bool),
        "motion_target": ((B, 18), torch.float32), "motion_mask": ((B, 3), torch.bool),
        "motion_dim_mask": ((B, 18), torch.bool),
        "action": ((B, 16, 44), torch.float32), "action_mask": ((B, 16, 44), torch.bool),
    }
    for key, (shape, dtype) in expect.items():
        assert tuple(b[key].shape) == shape, key
        assert b[key].dtype == dtype, key
        if dtype == torch.float32:
            assert torch.isfinite(b[key]).all(), key
    for key in ID_KEYS:
        assert b[key].shape == (B,) and b[key].dtype == torch.int64
    assert isinstance(b["language"], list) and len(b["language"]) == B
    assert all(isinstance(s, str) and s for s in b["language"])
    # image slots: droid fills 0 and 1, human only 1, gr1 / inspire only 0; empty slots are zero
    names = dm.source_names
    for i in range(B):
        src = names[int(b["dataset"][i])]
        want = {"droid": [True, True], "human": [False, True]}.get(src, [True, False])
        assert b["image_mask"][i].tolist() == want
        for v in range(2):
            if not want[v]:
                assert (b["image"][i, :, v] == 0).all()
            else:
                assert b["image"][i, :, v].float().std() > 0
    # state/action padding is zero with a false mask
    assert (b["state"][~b["state_mask"]] == 0).all() and (b["action"][~b["action_mask"]] == 0).all()


def test_batch_ids_and_images_match_the_written_data(dm, corpus):
    b = raw_batches(dm, n=1)[0]
    names = dm.source_names
    for i in range(len(b["dataset"])):
        src, ep, t = names[int(b["dataset"][i])], int(b["episode"][i]), int(b["frame"][i])
        g = t + goal_k(dm, int(b["dataset"][i]))
        if src == "droid":
            ref = corpus["droid"].episodes[ep]["videos"]["observation.images.wrist_left"][[t, g]]
            got = b["image"][i, :, 1].permute(0, 2, 3, 1).float().numpy()  # (2, 24, 32, 3)
            ref_small = torch.nn.functional.interpolate(torch.from_numpy(ref).permute(0, 3, 1, 2).float(),
                                                        size=(24, 32), mode="bilinear", antialias=True)
            assert np.abs(got - ref_small.permute(0, 2, 3, 1).numpy()).mean() < 6.0  # codec + resize error
        if src != "human":
            st = state_of(corpus, src, ep, t)
            assert np.allclose(b["state"][i, : st.shape[0]].numpy(), st, atol=1e-5)
            assert b["state_mask"][i].sum() == st.shape[0]


def test_worker_processes_deliver_the_same_batches(corpus):
    """Two persistent workers (fork) give exactly the in-process batches, in sampler order."""
    a = make_dm(corpus, names=("gr1", "human"), batch_size=4, num_workers=0, samples_per_epoch=16)
    b = make_dm(corpus, names=("gr1", "human"), batch_size=4, num_workers=2, samples_per_epoch=16)
    la, lb = a.train_dataloader(), b.train_dataloader()
    firsts = []
    for epoch in range(2):  # two epochs: the persistent workers serve the new draw
        la.sampler.set_epoch(epoch), lb.sampler.set_epoch(epoch)
        xs, ys = list(la), list(lb)
        assert len(xs) == len(ys) > 0
        for x, y in zip(xs, ys):
            for k in x:
                if isinstance(x[k], torch.Tensor):
                    assert torch.equal(x[k], y[k]), k
                else:
                    assert x[k] == y[k]
        firsts.append(xs[0]["frame"])
    assert not torch.equal(firsts[0], firsts[1])


def test_reads_the_dataset_lerobot_wrote(reference):
    """tests/artifacts/reference/lerobot_written/droid_v30: written by lerobot 0.4.4 itself (AV1, files rolled over)."""
    root = reference / "lerobot_written" / "droid_v30"
    expected = np.load(reference / "lerobot_written" / "droid_v30.expected.npz")
    d = GalaDataModule({"droid": {"embodiment": "robotiq_2f85", "root": str(root),
                                  "cameras": {"observation.images.exterior_1_left": 0,
                                              "observation.images.wrist_left": 1}}},
                       num_views=2, image_size=(48, 80), num_points=64, batch_size=8, num_workers=0, augment=None)
    d.setup()
    starts = {e.episode_index: e.dataset_from_index for e in d.sources[0].reader.episodes}
    index = list(expected["index"])
    matched = 0
    for raw in d.val_dataloader():  # every validation pair once; lerobot's values are for every 7th index
        b = d.make_geometry(raw, train=False)
        for i in range(len(b["frame"])):
            g = starts[int(b["episode"][i])] + int(b["frame"][i])
            if g in index:
                j = index.index(g)
                matched += 1
                np.testing.assert_allclose(b["state"][i, :8].numpy(), expected["state"][j], atol=1e-6)
                img = b["image"][i, 0, 0].float().numpy() / 255.0  # (3, 48, 80): no resize at the native size
                assert np.abs(img - expected["img::observation.images.exterior_1_left"][j]).mean() < 0.02
    assert matched > 0
    assert b["points_mask"][:, :, 1].all() and not b["points_mask"][:, :, 0].any()


# ------------------------------------------------------------------------------------------------------ robots
@pytest.mark.parametrize(("n_points", "oversample", "draw"), [(256, 4, "uniform"), (1024, 4, "uniform"),
                                                              (1024, 1, "uniform"), (256, 4, "stratified")])
def test_robot_clouds_equal_end_effector_point_cloud(corpus, n_points, oversample, draw):
    d = make_dm(corpus, names=("gr1", "droid", "inspire"), num_points=n_points, bank_oversample=oversample,
                robot_draw=draw)
    raw = raw_batches(d, n=1)[0]
    b = d.make_geometry(clone(raw), train=False)
    names = d.source_names
    checked = set()
    for i in range(len(b["dataset"])):
        src, ep, t = names[int(b["dataset"][i])], int(b["episode"][i]), int(b["frame"][i])
        g = t + goal_k(d, int(b["dataset"][i]))
        emb = embodiments.get(source_cfg(corpus)[src]["embodiment"])
        for f, frame in enumerate((t, g)):
            state = torch.as_tensor(state_of(corpus, src, ep, frame), dtype=torch.float64)[None]
            for side, q in emb.state_to_joints(state).items():
                h = ("left", "right").index(side)
                ee = emb.end_effectors[side].with_bank(n_points, oversample * n_points)
                ref = ee.posed_bank(q.float())[0] @ emb.canonical_rotation[side].T * SCALE  # (k N, 3)
                got = b["points"][i, f, h]
                assert b["points_mask"][i, f, h]
                if oversample == 1:  # bank_size == n_points: deterministic, bank order
                    torch.testing.assert_close(got, ref, atol=1e-5, rtol=0)
                else:  # a random subset of the posed bank of k N points
                    dist = cdist(got, ref)
                    assert dist.min(dim=1).values.max() < 1e-5
                    assert torch.unique(dist.argmin(dim=1)).numel() == n_points  # without replacement
                    if draw == "stratified":  # one point of each stratum of `oversample` bank points
                        assert torch.equal(dist.argmin(dim=1).sort().values // oversample, torch.arange(n_points))
                # the wrist slot is the root origin
                assert torch.allclose(b["keypoints"][i, f, h, 0], torch.zeros(3), atol=1e-6)
            for side in {"left", "right"} - set(emb.state_to_joints(state)):
                h = ("left", "right").index(side)
                assert not b["points_mask"][i, f, h] and (b["points"][i, f, h] == 0).all()
        checked.add(src)
    assert checked == {"gr1", "droid", "inspire"}


def test_robot_keypoint_slots(dm):
    b = dm.make_geometry(raw_batches(dm, n=1)[0], train=False)
    names = dm.source_names
    for i in range(len(b["dataset"])):
        src = names[int(b["dataset"][i])]
        sm = b["keypoints_slot_mask"][i]
        if src == "droid":  # gripper: root + two jaw tips (thumb_tip, index_tip), right hand only
            assert sm[:, 1].tolist() == [[True, False, False, False, False, False, True, True, False, False, False]] * 2
            assert not sm[:, 0].any()
            # the jaw tips lie on the gripper's cloud surface region: within 2 cm of some cloud point
            for f in range(2):
                tips = b["keypoints"][i, f, 1, 6:8]
                assert cdist(tips, b["points"][i, f, 1]).min(dim=1).values.max() < 0.2  # 2 cm x 10
        elif src in ("gr1", "inspire"):
            hands = [0, 1] if src == "gr1" else [1]
            for h in hands:
                assert sm[:, h].all()
                for f in range(2):  # fingertips are farther from the wrist than the MCPs
                    kp = b["keypoints"][i, f, h]
                    assert (kp[6:].norm(dim=-1).mean() > kp[1:6].norm(dim=-1).mean())


# ------------------------------------------------------------------------------------------------------ humans
@pytest.mark.parametrize("pair_frame", ["own", "start"])
def test_human_clouds_lie_on_the_canonical_mesh(corpus, pair_frame):
    d = make_dm(corpus, names=("human", "inspire"), pair_frame=pair_frame, num_points=128, batch_size=12)
    raw = raw_batches(d, n=1)[0]
    b = d.make_geometry(raw, train=False)
    sidecar = HandSidecar(corpus["human"].root)
    faces = sidecar.faces
    names = d.source_names
    n_checked = 0
    for i in range(len(b["dataset"])):
        if names[int(b["dataset"][i])] != "human":
            continue
        ep, t = int(b["episode"][i]), int(b["frame"][i])
        g = t + goal_k(d, int(b["dataset"][i]))
        hd = sidecar.frames(ep, [t, g])
        for f in range(2):
            for h in range(2):
                ref_f = 0 if pair_frame == "start" else f
                ok = bool(hd["valid"][f, h] and hd["valid"][ref_f, h])
                assert bool(b["points_mask"][i, f, h]) == ok
                if not ok:
                    assert (b["points"][i, f, h] == 0).all() and (b["keypoints"][i, f, h] == 0).all()
                    assert not b["keypoints_slot_mask"][i, f, h].any()
                    continue
                R, w = palm_frame_np(hd["keypoints"][ref_f, h].astype(np.float64))
                local = (hd["vertices"][f, h].astype(np.float64) - w) @ R * SCALE
                pts = b["points"][i, f, h].double().numpy()
                assert surface_distance(local, faces, pts).max() < 1e-4
                kp = (hd["keypoints"][f, h].astype(np.float64) - w) @ R * SCALE
                np.testing.assert_allclose(b["keypoints"][i, f, h].numpy(), kp[HUMAN_KP], atol=1e-4)
                n_checked += 1
    assert n_checked > 0


def test_invalid_hands_are_zero_with_false_masks(corpus):
    """The human fixture's left hand is undetected in the first 3 frames of each episode."""
    d = make_dm(corpus, names=("human",), goal_offset_s=0.1, batch_size=64)  # k = 3 at 30 fps
    d.setup()
    hit = 0
    for raw in d.val_dataloader():
        b = d.make_geometry(raw, train=False)
        for i in range(len(b["frame"])):
            t = int(b["frame"][i])
            for f, frame in enumerate((t, t + 3)):
                undetected = frame < 3
                assert bool(b["points_mask"][i, f, 0]) == (not undetected)
                assert b["points_mask"][i, f, 1]
                if undetected:
                    hit += 1
                    assert (b["points"][i, f, 0] == 0).all() and (b["keypoints"][i, f, 0] == 0).all()
    assert hit > 0
    assert (b["native_mask"] == 0).all() and (b["motion_mask"] == 0).all() and (b["state_mask"] == 0).all()


# ------------------------------------------------------------------------------------------------------ augment
def _similarity(src: torch.Tensor, dst: torch.Tensor):
    """Least-squares dst ~ s R src + t (Umeyama)."""
    src, dst = src.double(), dst.double()
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, c = src - mu_s, dst - mu_d
    U, S, Vt = torch.linalg.svd(c.T @ a)
    D = torch.eye(3, dtype=torch.float64)
    D[2, 2] = torch.sign(torch.linalg.det(U @ Vt))
    R = U @ D @ Vt
    s = (S * D.diagonal()).sum() / (a * a).sum()
    return s, R, mu_d - s * R @ mu_s


def test_augmentation_training_only_and_pair_consistent(corpus):
    # bank_oversample=1: robot clouds are the whole posed bank, the same points in training and evaluation draws, so
    # the augmentation is recovered point by point
    d = make_dm(corpus, names=("gr1", "droid"), num_points=1024, augment=PairAugment(), batch_size=8,
                bank_oversample=1)
    raw = raw_batches(d, n=1)[0]
    plain = d.make_geometry(clone(raw), train=False)
    again = d.make_geometry(clone(raw), train=False)
    torch.testing.assert_close(plain["points"], again["points"], rtol=0, atol=0)  # no augmentation, deterministic
    # Lightning decides: on_after_batch_transfer augments only while the trainer is training
    for training in (False, True):
        d.trainer = type("T", (), {"training": training, "current_epoch": 0})()  # what the datamodule reads
        out = d.on_after_batch_transfer(clone(raw), 0)
        same = torch.equal(out["points"], plain["points"])
        assert same is (not training)
    d.trainer = None
    aug = d.make_geometry(clone(raw), train=True)
    for i in range(len(raw["frame"])):
        for h in range(2):
            if not plain["points_mask"][i, 0, h]:
                assert (aug["points"][i, :, h] == 0).all()
                continue
            s, R, t = _similarity(plain["points"][i, 0, h], aug["points"][i, 0, h])
            assert 0.97 - 1e-4 <= float(s) <= 1.03 + 1e-4
            angles = Rotation.from_matrix(R.numpy()).as_euler("xyz", degrees=True)
            assert np.all(np.abs(angles) <= 5.0 + 1e-3)
            assert float(t.abs().max()) <= 0.01 + 1e-4
            # the start's transform also maps the goal cloud and the keypoints
            for key in ("points", "keypoints"):
                for f in range(2):
                    pred = (s * plain[key][i, f, h].double() @ R.T + t).float()
                    m = plain["keypoints_slot_mask"][i, f, h] if key == "keypoints" else slice(None)
                    torch.testing.assert_close(aug[key][i, f, h][m], pred[m], atol=1e-4, rtol=0)
    assert not torch.equal(aug["points"], plain["points"])


def _unmoved(raw):
    """The raw batch with every goal frame replaced by its start frame: joints, hand mesh and wrist pose."""
    b = clone(raw)
    for key in ("joints", "joints_mask", "hand_vertices", "hand_keypoints", "hand_valid", "wrist_pose",
                "wrist_pose_mask"):
        b[key][:, 1] = b[key][:, 0]
    return b


def test_copy_the_start_floor_is_alike_for_robots_and_humans(corpus):
    """(c) App. A-b: robot clouds are resampled from the posed banks each frame, as human clouds are from the mesh,
    so for a pair that did not move, predicting the start ("copy the start") has a Chamfer distance > 0 for robots
    too, of the same order as a human pair's. Compared per point area (Chamfer / (surface area / N): the floor of two
    area-uniform samples of N points scales with A / N), measured at N = 1024: human 0.60, robotiq 0.37, inspire
    0.26, gr1 0.19 (a bank of N points gave exactly 0 for every robot pair). The rest of the gap is the shapes (thin
    fingers, overlapping geoms): against independent samples of their own posed surface the robots sit at the
    expected ~(1 - 1/4) (tests/geometry/test_end_effector.py)."""
    from gala_exp.geometry.chamfer import chamfer_distance

    N = 1024
    d = make_dm(corpus, num_points=N, batch_size=32)
    raw = _unmoved(raw_batches(d, n=1)[0])
    faces = {s.dataset_id: np.asarray(s.hands.faces) for s in d.sources if s.hands is not None}
    for train in (False, True):  # evaluation (pair-id seeded) and training (the run's generator) draws
        b = d.make_geometry(clone(raw), train=train)
        floor = {"robot": [], "human": []}
        for i in range(len(b["frame"])):
            emb = embodiments.get(d.embodiment_names[int(b["embodiment"][i])])
            for h, side in enumerate(("left", "right")):
                if not b["points_mask"][i, 0, h]:
                    continue
                start, goal = b["points"][i, 0, h].double(), b["points"][i, 1, h].double()
                if emb.kind == "human":
                    ds = int(b["dataset"][i])
                    verts = raw["hand_vertices"][i, 0, h].double().numpy()[: int(faces[ds].max()) + 1]
                    area = trimesh.Trimesh(verts, faces[ds], process=False).area
                else:
                    area = float(emb.end_effector(side).link_areas.double().sum())
                chamfer = float(chamfer_distance(start[None], goal[None]))
                floor["human" if emb.kind == "human" else "robot"].append(chamfer / (area * SCALE**2 / N))
        assert floor["robot"] and floor["human"], floor
        robot, human = np.array(floor["robot"]), np.array(floor["human"])
        assert np.all(robot > 0), robot
        ratio = robot.mean() / human.mean()
        assert 0.2 < ratio < 1.5, (train, robot.mean(), human.mean())


def test_same_seed_same_clouds_other_seed_other_clouds(corpus):
    """(d) Robot clouds are drawn from the seeded training generator: the same seed gives identical clouds, another
    seed other ones (no augmentation here, so only the resample differs); evaluation clouds are reproducible."""
    dms = [make_dm(corpus, names=("gr1", "droid", "inspire"), num_points=1024, seed=s) for s in (0, 0, 1)]
    raw = raw_batches(dms[0], n=1)[0]
    a, b, c = (m.make_geometry(clone(raw), train=True)["points"] for m in dms)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, c)
    # the next batch of one run draws fresh points for the same input
    assert not torch.equal(a, dms[0].make_geometry(clone(raw), train=True)["points"])
    e1, e2 = (m.make_geometry(clone(raw), train=False)["points"] for m in dms[:2])
    torch.testing.assert_close(e1, e2, rtol=0, atol=0)


def test_evaluation_clouds_are_reproducible_training_clouds_fresh(dm):
    raw = raw_batches(dm, n=1)[0]
    a, b = dm.make_geometry(clone(raw), train=False), dm.make_geometry(clone(raw), train=False)
    torch.testing.assert_close(a["points"], b["points"], rtol=0, atol=0)  # same batch -> same resampling
    c, d = dm.make_geometry(clone(raw), train=True), dm.make_geometry(clone(raw), train=True)
    assert not torch.equal(c["points"], d["points"])


# ------------------------------------------------------------------------------------------------------ motion
def test_motion_target_equals_hand_computed_value(corpus):
    d = make_dm(corpus, stage="probe", probe_fractions=(2, 1, 1), batch_size=64)
    d.setup()
    seen = set()
    for raw in d.val_dataloader():
        b = d.make_geometry(raw, train=False)
        for i in range(len(b["frame"])):
            src, ep, t = d.source_names[int(b["dataset"][i])], int(b["episode"][i]), int(b["frame"][i])
            g = t + d.indices["val"][int(b["dataset"][i])].k
            y, m, dm_ = b["motion_target"][i].numpy(), b["motion_mask"][i].tolist(), b["motion_dim_mask"][i]
            if src == "inspire":
                s0, s1 = (state_of(corpus, src, ep, f).astype(np.float64) for f in (t, g))

                def rot(s):  # independent 6-D -> matrix: numpy QR, sign-fixed
                    q, r = np.linalg.qr(np.stack([s[3:6], s[6:9]], 1))
                    q = q * np.sign(np.diag(r))
                    return np.column_stack([q, np.cross(q[:, 0], q[:, 1])])

                R0, R1 = rot(s0), rot(s1)
                np.testing.assert_allclose(y[0:3], R0.T @ (s1[:3] - s0[:3]), atol=1e-5)
                np.testing.assert_allclose(y[3:6], Rotation.from_matrix(R0.T @ R1).as_rotvec(), atol=1e-5)
                np.testing.assert_allclose(y[6:18], s1[9:21] - s0[9:21], atol=1e-5)
                assert m == [True, True, True] and dm_.all()
            elif src == "gr1":
                s0, s1 = (state_of(corpus, src, ep, f) for f in (t, g))
                ref = np.concatenate([s1[7:13] - s0[7:13], s1[29:35] - s0[29:35]])
                np.testing.assert_allclose(y[6:18], ref, atol=1e-5)
                assert m == [False, False, True] and dm_[6:].all() and not dm_[:6].any()
                assert (y[:6] == 0).all()
            elif src == "droid":
                s0, s1 = (state_of(corpus, src, ep, f) for f in (t, g))
                np.testing.assert_allclose(y[6], s1[7] - s0[7], atol=1e-6)
                assert m == [False, False, True] and dm_.tolist() == [False] * 6 + [True] + [False] * 11
                assert (y[7:] == 0).all()
            else:
                assert m == [False, False, False] and not dm_.any() and (y == 0).all()
            seen.add(src)
    assert seen == {"gr1", "droid", "human", "inspire"}


def test_pair_frame_start_robot_goal_in_start_frame(corpus):
    """Goal cloud in the start's root frame = the recorded relative wrist pose applied to the goal's own cloud."""
    own = make_dm(corpus, names=("inspire",), num_points=1024)
    start = make_dm(corpus, names=("inspire",), num_points=1024, pair_frame="start")
    raw = raw_batches(own, n=1)[0]
    a = own.make_geometry(clone(raw), train=False)
    b = start.make_geometry(clone(raw), train=False)
    C = embodiments.get("inspire").canonical_rotation["right"].double()
    for i in range(len(raw["frame"])):
        ep, t = int(raw["episode"][i]), int(raw["frame"][i])
        g = t + own.indices["train"][0].k
        s0, s1 = (state_of(corpus, "inspire", ep, f).astype(np.float64) for f in (t, g))
        R0 = torch.as_tensor(Rotation.from_matrix(np.stack([s0[3:6], s0[6:9], np.cross(s0[3:6], s0[6:9])], 1))
                             .as_matrix())
        R1 = torch.as_tensor(Rotation.from_matrix(np.stack([s1[3:6], s1[6:9], np.cross(s1[3:6], s1[6:9])], 1))
                             .as_matrix())
        dp = torch.as_tensor(s1[:3] - s0[:3])
        root_goal = a["points"][i, 1, 1].double() / SCALE @ C  # canonical -> root (C orthonormal)
        pred = ((root_goal @ R1.T + dp) @ R0) @ C.T * SCALE  # goal root -> world offset -> start root -> canonical
        torch.testing.assert_close(b["points"][i, 1, 1].double(), pred, atol=1e-4, rtol=0)
        torch.testing.assert_close(b["points"][i, 0, 1], a["points"][i, 0, 1])


# ------------------------------------------------------------------------------------------------------ splits
@pytest.mark.parametrize("stage", ["stage1", "probe"])
def test_splits_leak_no_episode(corpus, stage):
    d = make_dm(corpus, stage=stage, probe_fractions=(2, 1, 1), batch_size=4)
    d.setup()
    splits = ("train", "val", "test") if stage == "probe" else ("train", "val")
    for name in d.source_names:
        parts = d.splits[name]
        assert set(parts) == set(splits)
        all_eps = set(d.sources[d.source_names.index(name)].table.episode_index.tolist())
        sets = [set(parts[s].tolist()) for s in splits]
        assert set().union(*sets) == all_eps
        assert sum(len(s) for s in sets) == len(all_eps)  # pairwise disjoint
    # every pair a split's loader draws (its sampler, decoded) lies in that split's episodes; one real batch each
    loaders = {"train": d.train_dataloader(), "val": d.val_dataloader()}
    if stage == "probe":
        loaders["test"] = d.test_dataloader()
    for split, loader in loaders.items():
        allowed = {(d.source_names.index(n), e) for n in d.source_names for e in d.splits[n][split].tolist()}
        drawn = {d.datasets[split].locate(i)[:2] for i in loader.sampler}
        assert drawn and drawn <= allowed, split
        raw = next(iter(loader))
        assert set(zip(raw["dataset"].tolist(), raw["episode"].tolist())) <= allowed


def test_split_seed_is_independent_of_the_run_seed(corpus):
    a, b = make_dm(corpus, seed=42), make_dm(corpus, seed=43)
    a.setup(), b.setup()
    for name in a.source_names:
        for split in ("train", "val"):
            np.testing.assert_array_equal(a.splits[name][split], b.splits[name][split])


# ------------------------------------------------------------------------------------------------------ errors
def _with(corpus, name, **changes):
    cfg = source_cfg(corpus, (name,))
    cfg[name] = {**cfg[name], **changes}
    return cfg


@pytest.mark.parametrize("case", [
    "missing_root", "no_root", "hub_id", "unregistered_embodiment", "camera", "state_key", "state_width",
    "no_sidecar", "pair_frame_start", "state_dim", "stage2_no_action", "modality_group", "view_slot",
])
def test_bad_inputs_give_clear_errors_at_setup(corpus, tmp_path, case):
    kw = dict(num_workers=0, goal_offset_s=OFFSET_S, min_val_episodes=1, num_views=2)
    if case == "missing_root":
        sources, err, match = _with(corpus, "droid", root=str(tmp_path / "nowhere")), FileNotFoundError, \
            r"source 'droid'.*nowhere does not exist.*data=mini"
    elif case == "no_root":
        sources, err, match = _with(corpus, "droid", root=None), FileNotFoundError, r"source 'droid' has no root"
    elif case == "hub_id":
        sources, err, match = _with(corpus, "droid", root="lerobot/droid_1.0.1"), ValueError, r"Hugging Face Hub id"
    elif case == "unregistered_embodiment":
        sources, err, match = _with(corpus, "droid", embodiment="robotiq_3f"), KeyError, \
            r"source 'droid'.*unknown embodiment 'robotiq_3f'"
        kw["embodiments"] = ["robotiq_2f85", "robotiq_3f"]
    elif case == "camera":
        sources, err, match = _with(corpus, "droid", cameras={"observation.images.top": 0}), KeyError, \
            r"source 'droid'.*observation.images.top.*observation.images.exterior_1_left"
    elif case == "state_key":
        sources, err, match = _with(corpus, "droid", state_key="observation.joints"), KeyError, \
            r"source 'droid'.*observation.joints.*available.*observation.state"
    elif case == "state_width":
        sources, err, match = _with(corpus, "gr1", embodiment="robotiq_2f85"), ValueError, \
            r"source 'gr1'.*44 dims.*accepts \[8\]"
    elif case == "no_sidecar":
        sources, err, match = _with(corpus, "droid", embodiment="human_hand"), FileNotFoundError, \
            r"source 'droid'.*hand sidecar"
    elif case == "pair_frame_start":
        sources, err, match = source_cfg(corpus, ("inspire", "droid")), ValueError, \
            r"pair_frame='start'.*'droid'"
        kw["pair_frame"] = "start"
    elif case == "state_dim":
        sources, err, match = source_cfg(corpus, ("gr1",)), ValueError, r"source 'gr1'.*44 dims > state_dim 21"
        kw["state_dim"] = 21
    elif case == "stage2_no_action":
        sources, err, match = source_cfg(corpus, ("human",)), KeyError, r"source 'human'.*stage 2 needs actions"
        kw["stage"] = "stage2"
    elif case == "view_slot":
        sources, err, match = source_cfg(corpus, ("droid",)), ValueError, \
            r"source 'droid'.*wrist_left.*slots \[1\].*num_views is 1"
        kw["num_views"] = 1
    else:
        sources, err, match = _with(corpus, "gr1", state_groups=["left_arm", "tail"]), KeyError, \
            r"source 'gr1'.*\['tail'\].*available.*left_arm"
    d = GalaDataModule(sources, **kw)  # construction does no I/O
    with pytest.raises(err, match=match):
        d.setup()


def test_build_if_missing_builds_the_mini_corpus_under_the_roots_parent(corpus, tmp_path, monkeypatch):
    import shutil

    from gala_exp.synth.mini import corpus as mini_corpus

    calls = []

    def fake_ensure_corpus(root, seed=0, progress=True, **kw):  # stands in for minutes of rendering
        calls.append(Path(root))
        for name in ("gr1", "human"):
            if not (Path(root) / name).exists():
                shutil.copytree(corpus[name].root, Path(root) / name)
        (Path(root) / "corpus.json").write_text("{}")
        return {n: Path(root) / n for n in ("gr1", "human")}

    monkeypatch.setattr(mini_corpus, "ensure_corpus", fake_ensure_corpus)
    sources = source_cfg(corpus, ("gr1", "human"))
    for name in sources:
        sources[name]["root"] = str(tmp_path / "mini" / name)
    d = GalaDataModule(sources, num_views=2, num_workers=0, goal_offset_s=OFFSET_S, build_if_missing=True)
    d.setup()
    assert calls == [tmp_path / "mini"] and len(d.datasets["train"]) > 0
    # existing roots that are not a mini corpus are never handed to the builder
    d2 = GalaDataModule(source_cfg(corpus, ("gr1",)), num_views=2, num_workers=0, goal_offset_s=OFFSET_S,
                        build_if_missing=True)
    d2.setup()
    assert calls == [tmp_path / "mini"]
    # without build_if_missing a missing root is the clear error
    with pytest.raises(FileNotFoundError, match="data=mini"):
        GalaDataModule({"gr1": {**sources["gr1"], "root": str(tmp_path / "other" / "gr1")}}, num_views=2,
                       num_workers=0).setup()


def test_construction_errors():
    with pytest.raises(KeyError, match="outside the vocabulary"):
        GalaDataModule({"a": {"embodiment": "octopus", "root": "/x"}})
    with pytest.raises(ValueError, match="stage must be one of"):
        GalaDataModule({"a": {"embodiment": "human_hand", "root": "/x"}}, stage="stage3")
    with pytest.raises(ValueError, match="unknown keys"):
        GalaDataModule({"a": {"embodiment": "human_hand", "root": "/x", "camera": {}}})
    with pytest.raises(ValueError, match="num_embodiments=3"):
        GalaDataModule({"a": {"embodiment": "human_hand", "root": "/x"}}, num_embodiments=3)
    with pytest.raises(ValueError, match="bank_oversample"):
        GalaDataModule({"a": {"embodiment": "human_hand", "root": "/x"}}, bank_oversample=0)
    with pytest.raises(ValueError, match="robot_draw"):
        GalaDataModule({"a": {"embodiment": "human_hand", "root": "/x"}}, robot_draw="fps")


# ------------------------------------------------------------------------------------------------------ configs
EXPOSED = ("image_size", "num_views", "num_points", "native_dim", "num_embodiments", "state_dim", "action_dim",
           "action_horizon", "batch_size")


def _load(option: str, data_dir: Path):
    import hydra

    cfg = OmegaConf.create({"paths": {"data_dir": str(data_dir)}, "seed": 42,
                            "data": OmegaConf.load(CONF / f"{option}.yaml")})
    return cfg, hydra.utils.instantiate(cfg.data)


@pytest.mark.parametrize("option", ["mini", "gala_mixture", "robocasa_gr1", "v2r_probe"])
def test_data_configs_instantiate_and_fail_clearly_at_setup(option, tmp_path, monkeypatch):
    for var in ("GALA_DROID_ROOT", "GALA_EGODEX_ROOT", "GALA_HOI4D_ROOT", "GALA_ROBOCASA_GR1_ROOT",
                "GALA_V2R_ROBOT_ROOT", "GALA_V2R_HUMAN_ROOT", "GALA_V2R_PROBE_ROOT"):
        monkeypatch.delenv(var, raising=False)
    cfg, d = _load(option, tmp_path / "data")
    assert isinstance(d, GalaDataModule)
    for key in EXPOSED:
        assert key in cfg.data, key
    assert d.num_embodiments == cfg.data.num_embodiments == len(cfg.data.embodiments)
    assert list(d.image_size) == list(cfg.data.image_size) and d.num_points == cfg.data.num_points
    assert d.bank_oversample == cfg.data.bank_oversample == 4  # App. A-b: robot banks of 4N, resampled per frame
    assert set(cfg.data) == set(OmegaConf.load(CONF / "mini.yaml")), "one schema for the whole data group"
    assert isinstance(d.augment, PairAugment)
    if option == "mini":
        assert d.build_if_missing  # setup would build the corpus: not in a unit test
        return
    with pytest.raises(FileNotFoundError, match="does not exist"):
        d.setup()


def test_config_contents_follow_the_paper(tmp_path):
    cfg, d = _load("gala_mixture", tmp_path)
    frames = {k: v.frames for k, v in cfg.data.sources.items()}
    assert frames == {"droid": 27044326, "egodex": 15649158, "hoi4d": 891600, "robocasa_gr1": 5820277,
                      "v2r_robot": 987915, "v2r_human": 231727}
    emb = {k: v.embodiment for k, v in cfg.data.sources.items()}
    assert emb == {"droid": "robotiq_2f85", "egodex": "human_hand", "hoi4d": "human_hand",
                   "robocasa_gr1": "gr1_fourier", "v2r_robot": "xhand", "v2r_human": "human_hand"}
    cfg, d = _load("robocasa_gr1", tmp_path)
    from gala_testing import REFERENCE

    tsv = REFERENCE / "robocasa_gr1_tabletop_tasks.tsv"
    envs = [line.split("\t")[0] for line in tsv.read_text().splitlines()[1:] if line.strip()]
    roots = [Path(s.root).name for s in cfg.data.sources.values()]
    assert roots == [e.split("/", 1)[1].removesuffix("_Env") for e in envs]
    assert len(cfg.data.sources) == 24 and cfg.data.weighting == "uniform" and cfg.data.stage == "stage2"
    cfg, d = _load("v2r_probe", tmp_path)
    assert cfg.data.stage == "probe" and list(cfg.data.probe_fractions) == [43580, 7008, 6884]
    assert cfg.data.state_dim == 21


def test_keypoints_in_start_wrist_poses_per_source(dm):
    """METIS' start-frame keypoints: arm sources (gr1, droid) get their wrist pose by FK, full-pose and
    human sources from the state / the palm frame, so every valid goal has its wrist slot; the start frame is the
    own-frame keypoints; and a goal's wrist slot is the wrist displacement, non-zero where the wrist moved."""
    raw = raw_batches(dm, n=1)[0]
    b = dm.make_geometry(raw, train=False)
    names = dm.source_names
    moved = 0
    for i in range(b["dataset"].shape[0]):
        src = dm.sources[int(b["dataset"][i])]
        assert src.wrist_source == {"gr1_fourier": "arm", "robotiq_2f85": "arm", "inspire": "state",
                                    "human_hand": "keypoints"}[src.embodiment.name], names
        for h in range(2):
            if src.kind != "human":  # the state's pose (full pose) or the arm joints the device's FK reads
                shipped = raw["wrist_pose_mask"] if src.full_pose else raw["arm_joints_mask"]
                assert bool(shipped[i, 0, h]) == bool(raw["joints_mask"][i, 0, h])
            m = b["keypoints_in_start_slot_mask"][i, :, h]
            assert m.tolist() == b["keypoints_slot_mask"][i, :, h].tolist()  # every wrist pose is known here
            s0 = b["keypoints_slot_mask"][i, 0, h]
            torch.testing.assert_close(b["keypoints_in_start"][i, 0, h][s0], b["keypoints"][i, 0, h][s0])
            if m[1, 0] and m[0, 0]:
                moved += int(float(b["keypoints_in_start"][i, 1, h, 0].norm()) > 1e-3)
    assert moved > 0


# ------------------------------------------------------------------------------------- arm FK: device-only, gated
def _pairs_per_source(d, per_source=3):
    """A few training pair ids of every source (the dataset's global ids)."""
    ds, picked, seen = d.datasets["train"], [], {}
    for i in range(len(ds)):
        s = ds.locate(i)[0]
        if seen.get(s, 0) < per_source:
            picked.append(i)
            seen[s] = seen.get(s, 0) + 1
    assert len(seen) == len(d.sources)
    return picked


def _no_fk(*_, **__):
    raise AssertionError("arm FK called")


def test_gala_data_path_runs_no_arm_fk(corpus, monkeypatch):
    """The default job (keypoint_frame="own": GALA, OPFA, native kinematics): neither the workers nor the device
    run the arm FK, and the batch carries no keypoints_in_start."""
    from gala_exp.data.collate import collate
    from gala_exp.embodiments.arms import WristChain
    from gala_exp.embodiments.registry import Embodiment

    monkeypatch.setattr(Embodiment, "arm_wrist_pose", _no_fk)
    monkeypatch.setattr(WristChain, "__call__", _no_fk)
    d = make_dm(corpus, augment=None)
    assert d.keypoint_frame == "own"
    d.setup()
    ds = d.datasets["train"]
    raw = collate([ds[i] for i in _pairs_per_source(d)])
    b = d.make_geometry(raw, train=True)
    assert list(b) == [k for k in BATCH_KEYS if k not in ("keypoints_in_start", "keypoints_in_start_slot_mask")]
    assert raw["arm_joints_mask"].any()  # the arm joints are shipped all the same (a slice of the state)


def test_metis_arm_fk_batched_on_device_equals_the_per_sample_reference(corpus, monkeypatch):
    """keypoint_frame="start" (METIS): the workers still run no FK; the device runs one chain call per arm
    embodiment and side for the whole batch, and keypoints_in_start equals the per-sample path it replaced
    (``Embodiment.arm_wrist_pose`` of each sample's raw float64 state, written into the collated float32 poses)."""
    from gala_exp.data.clouds import CloudBuilder
    from gala_exp.data.collate import collate
    from gala_exp.embodiments.arms import WristChain
    from gala_exp.embodiments.registry import Embodiment

    per_sample = Embodiment.arm_wrist_pose
    chain_call = WristChain.__call__
    calls = []
    monkeypatch.setattr(Embodiment, "arm_wrist_pose", _no_fk)
    monkeypatch.setattr(WristChain, "__call__", lambda self, q: calls.append(q.shape[0]) or chain_call(self, q))
    d = make_dm(corpus, augment=None, keypoint_frame="start")
    d.setup()
    ds = d.datasets["train"]
    ids = _pairs_per_source(d)
    raw = collate([ds[i] for i in ids])
    assert calls == []  # the workers ran no FK
    b = d.make_geometry(clone(raw), train=False)
    arm_rows = {(int(e), s) for e in raw["embodiment"][raw["arm_joints_mask"].flatten(1).any(1)].tolist()
                for s in d.cloud_builder.embodiments[int(e)].sides}
    assert len(calls) == len(arm_rows) == 3  # gr1 left, gr1 right, robotiq right: one call each for the batch

    # the reference: the per-sample worker path before the move
    ref = clone(raw)
    for row, i in enumerate(ids):
        s, ep, t, g = ds.locate(i)
        src = d.sources[s]
        if src.wrist_source != "arm":
            continue
        st = np.asarray(src.reader.get_frames(ep, np.array([t, g]), [src.state_key])[src.state_key],
                        dtype=np.float64).reshape(2, -1)
        finite = torch.from_numpy(np.isfinite(st).all(axis=1))
        for side, (R, p) in per_sample(src.embodiment, torch.from_numpy(np.where(np.isfinite(st), st, 0.0))).items():
            h = SIDES.index(side)
            ref["wrist_pose"][row, :, h, :3, :3] = torch.from_numpy(R.numpy().astype(np.float32))
            ref["wrist_pose"][row, :, h, :3, 3] = torch.from_numpy(p.numpy().astype(np.float32))
            ref["wrist_pose_mask"][row, :, h] = finite
    del ref["arm_joints"], ref["arm_joints_mask"]  # the builder then reads the reference poses as given
    cb = d.cloud_builder
    builder = CloudBuilder(cb.embodiments, cb.faces, num_points=cb.num_points, point_scale=cb.point_scale,
                           pair_frame=cb.pair_frame, augment=None, convention=cb.convention, seed=cb.seed)
    want = builder(ref, train=False)
    assert bool(want["keypoints_in_start_slot_mask"][:, 1, :, 0].any())
    for key in ("keypoints_in_start", "keypoints_in_start_slot_mask", "keypoints", "points"):
        torch.testing.assert_close(b[key], want[key], rtol=0, atol=0, msg=key)


def test_action_statistics_are_the_train_episodes_actions_in_group_order(corpus):
    """Stage 2 fits its per-key normalisation on these: every frame of every training episode, the columns of the
    source's action_groups in the order given (the released right-first order here), brute-forced from parquet."""
    import pyarrow.parquet as pq

    order = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]
    sources = _with(corpus, "gr1", action_groups=order, state_groups=order)
    args = dict(num_views=2, image_size=(24, 32), num_points=256, batch_size=4, num_workers=0,
                goal_offset_s=OFFSET_S, min_val_episodes=1, augment=None, point_scale=SCALE, seed=0)
    d = GalaDataModule(sources, stage="stage2", state_dim=29, action_dim=32, val_fraction=0.25, **args)
    d.setup()
    actions, mask = d.action_statistics()
    modality = json.loads((corpus["gr1"].root / "meta" / "modality.json").read_text())["action"]
    cols = np.concatenate([np.arange(modality[g]["start"], modality[g]["end"]) for g in order])
    ref = []
    for e in d.splits["gr1"]["train"].tolist():
        t = pq.read_table(corpus["gr1"].root / f"data/chunk-000/episode_{e:06d}.parquet", columns=["action"])
        ref.append(np.asarray(t.column("action").to_pylist())[:, cols])
    ref = np.concatenate(ref)
    assert actions.shape == (len(ref), 32) and mask[:, :29].all() and not mask[:, 29:].any()
    assert np.array_equal(actions[:, :29], ref)
    assert len(d.splits["gr1"]["val"]) >= 1 and len(ref) < 4 * 30  # validation episodes excluded
    # ... and the stage-2 batcher turns its batches into the VLA's inputs
    from gala_exp.processors.stage2 import ActionNormalizer, Stage2Batcher, embodiment_slots

    keys = [(g, modality[g]["end"] - modality[g]["start"]) for g in order]
    norm = ActionNormalizer.fit(actions, mask, keys)
    batcher = Stage2Batcher(keys, norm, embodiment_slots(d.embodiment_names))
    raw = next(iter(d.train_dataloader()))
    out = batcher(raw, train=False)
    B = raw["state"].shape[0]
    assert out["image"].shape == (B, 224, 224, 3) and out["image"].dtype == torch.uint8 and out["state"].shape == (B, 128)
    assert out["action"].shape == (B, 16, 128) and bool(out["has_action"].all())
    assert (out["embodiment_id"] == 24).all()  # gr1_fourier: the released GR-1 slot
    back = norm.denormalize(out["action"])
    m = out["action_mask"][..., :29]
    assert torch.allclose(back[m], raw["action"][..., :29][m].float(), atol=1e-4)
    assert torch.allclose(out["state"][:, :7], torch.sin(raw["state"][:, :7].double()).float(), atol=1e-6)
    with pytest.raises(KeyError, match="'action'"):
        batcher({k: v for k, v in raw.items() if k != "action"}, train=False)
