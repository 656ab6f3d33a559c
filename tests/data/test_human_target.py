"""The motion probe's human target (``data.motion.human_motion_target``, a source's ``motion_truth``): a human pair's
target is the right hand's wrist motion in its start frame and 12 named joint angles' change, computed from the
renderer's true poses — checked against scipy's rotations and a by-name lookup, and end to end through
``experiment=probe_human``'s datamodule on the tiny mini corpus, against the pose file read independently."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from gala_exp.data.motion import HUMAN_FINGER_JOINTS, human_motion_target
from gala_exp.data.sources import PairSource, SourceConfig
from gala_exp.embodiments.procedural_hand import JOINT_NAMES
from gala_testing import compose_config

POSE_FILE = "meta/procedural_hand_pose.npz"


def _by_hand(q_t, q_g, pose_t, pose_g):
    """(18,) target of one pair from scipy and the joints' names."""
    R_t = Rotation.from_quat(np.r_[pose_t[4:7], pose_t[3]]).as_matrix()  # scipy: x y z w
    R_g = Rotation.from_quat(np.r_[pose_g[4:7], pose_g[3]]).as_matrix()
    dp = R_t.T @ (pose_g[:3] - pose_t[:3])
    dr = Rotation.from_matrix(R_t.T @ R_g).as_rotvec()
    dq = [q_g[JOINT_NAMES.index(n)] - q_t[JOINT_NAMES.index(n)] for n in HUMAN_FINGER_JOINTS]
    return np.concatenate([dp, dr, dq])


@pytest.mark.parametrize("seed", range(5))
def test_the_human_target_is_the_wrists_motion_in_its_start_frame_and_twelve_named_joints(seed):
    rng = np.random.default_rng(seed)
    B = 8
    q_t, q_g = rng.uniform(-0.5, 1.5, (2, B, 20))
    pos = rng.normal(0, 0.3, (2, B, 3))
    quat = rng.normal(0, 1, (2, B, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    quat[..., 0] = np.abs(quat[..., 0]) * 0.3 + 0.05  # keep the rotation between frames under pi (rotvec unique)
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    pose = np.concatenate([pos, quat], -1)
    flipped = pose.copy()
    flipped[1, :, 3:] *= -1  # the same rotation: q and -q (the corpus stores scipy's sign, not a canonical one)
    for p in (pose, flipped):
        y, block, dims = human_motion_target(torch.tensor(q_t), torch.tensor(q_g), torch.tensor(p[0]),
                                             torch.tensor(p[1]), JOINT_NAMES)
        want = np.stack([_by_hand(q_t[b], q_g[b], pose[0, b], pose[1, b]) for b in range(B)])
        np.testing.assert_allclose(y.numpy(), want, atol=2e-6)
        assert block.all() and dims.all()
    # the angles are found by name, not by position
    order = np.random.default_rng(seed).permutation(20)
    y2, _, _ = human_motion_target(torch.tensor(q_t[:, order]), torch.tensor(q_g[:, order]), torch.tensor(pose[0]),
                                   torch.tensor(pose[1]), [JOINT_NAMES[i] for i in order])
    np.testing.assert_allclose(y2.numpy(), y.numpy(), atol=1e-7)


def test_a_pose_without_the_named_joints_is_refused():
    z = torch.zeros(1, 19)
    with pytest.raises(ValueError, match=r"lack \['ring_pip'\]"):
        human_motion_target(z, z, torch.zeros(1, 7), torch.zeros(1, 7), [n for n in JOINT_NAMES if n != "ring_pip"])


def test_probe_human_gives_every_human_pair_the_truths_target_and_leaves_the_other_sources_out(tiny_data_dir,
                                                                                             tmp_path):
    import hydra

    cfg = compose_config(["experiment=probe_human", "data.mini_scale=tiny", "data.num_workers=0"],
                         tmp_path=tmp_path, data_dir=tiny_data_dir)
    assert cfg.data.sources.human.root == str(tiny_data_dir / "mini" / "human")
    video = compose_config(["experiment=probe_human", "human_hands=video"], tmp_path=tmp_path,
                           data_dir=tiny_data_dir)
    assert video.data.sources.human.root == str(tiny_data_dir / "mini_video" / "human")
    swept = compose_config(["experiment=probe_human"], tmp_path=tmp_path, return_hydra_config=True)
    choices = str(swept.hydra.sweeper.params.human_hands).split(",")
    assert choices[0] == "truth" and len(choices) >= 2  # every sweep value names a root
    for c in choices:
        one = compose_config(["experiment=probe_human", f"human_hands={c}"], tmp_path=tmp_path,
                             data_dir=tiny_data_dir)
        assert one.data.sources.human.root == str(one.human_roots[c])

    dm = hydra.utils.instantiate(cfg.data)
    dm.setup()
    assert [s.name for s in dm.sources] == ["human"]  # robotiq, gr1, inspire: null, left out
    k = round(0.8 * dm.sources[0].reader.fps)
    with np.load(tiny_data_dir / "mini" / "human" / POSE_FILE) as z:
        truth = {key: z[key] for key in z.files}
    seen = 0
    for split in ("train", "val", "test"):
        ds = dm.datasets[split]
        for i in np.linspace(0, len(ds) - 1, 12).astype(int):
            item = ds[int(i)]
            _, e, t, g = ds.locate(int(i))
            assert (item["episode"], item["frame"], g - t) == (e, t, k)
            q, p = truth[f"episode_{e:06d}/joints"][:, 1], truth[f"episode_{e:06d}/wrist_pose"][:, 1]
            assert item["motion_dim_mask"].all() and item["motion_mask"].all()
            np.testing.assert_allclose(item["motion_target"], _by_hand(q[t], q[g], p[t], p[g]), atol=2e-5)
            seen += 1
    assert seen >= 32


def _source(root, **extra):
    cfg = SourceConfig.from_config({"embodiment": "human_hand", "root": str(root),
                                    "cameras": {"observation.images.ego_view": 0}, **extra}, name="human")
    from gala_exp import embodiments

    return PairSource(cfg, dataset_id=0, embodiment_id=embodiments.vocabulary().index("human_hand"))


def test_a_bad_motion_truth_fails_at_opening_naming_the_source(tiny_data_dir, tmp_path):
    human = tiny_data_dir / "mini" / "human"
    assert _source(human).truth is None  # App. B's default: no human target
    with pytest.raises(FileNotFoundError, match="motion_truth"):
        _source(human, motion_truth="meta/nowhere.npz")
    with np.load(human / POSE_FILE) as z:
        arrays = {key: z[key] for key in z.files}
    short = dict(arrays)
    short["episode_000001/joints"] = short["episode_000001/joints"][:-1]
    np.savez(tmp_path / "short.npz", **short)
    with pytest.raises(ValueError, match="episode_000001 has joints"):
        _source(human, motion_truth=str(tmp_path / "short.npz"))
    np.savez(tmp_path / "missing.npz", **{k: v for k, v in arrays.items() if not k.startswith("episode_000002")})
    with pytest.raises(KeyError, match="episode_000002"):
        _source(human, motion_truth=str(tmp_path / "missing.npz"))
    with pytest.raises(ValueError, match="motion_truth must be"):
        SourceConfig.from_config({"embodiment": "human_hand", "root": str(human), "motion_truth": 3}, name="h")
    from gala_exp import embodiments

    robot = SourceConfig.from_config({"embodiment": "inspire", "root": str(tiny_data_dir / "mini" / "inspire"),
                                      "cameras": {"observation.images.front": 0}, "motion_truth": POSE_FILE},
                                     name="inspire")
    with pytest.raises(ValueError, match="for human sources"):
        PairSource(robot, dataset_id=0, embodiment_id=embodiments.vocabulary().index("inspire"))


def test_the_probe_scores_a_human_targets_finger_block_in_radians():
    from gala_exp import embodiments
    from gala_exp.eval.probe import finger_units

    vocab = embodiments.vocabulary()
    units = finger_units(vocab)
    assert units[vocab.index("human_hand")] == ["rad"] * 12
    assert units[vocab.index("robotiq_2f85")][:2] == ["opening", None]  # the others: their registry's units
