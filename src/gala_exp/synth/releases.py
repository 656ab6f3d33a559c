"""Fixtures in the raw releases' own layouts, written from their documented schemas (nothing here is downloaded).

The converters of `gala_exp.prepare` read the releases of Table VIII as they are distributed; these writers make
small releases in the same layouts so that every converter runs end to end here:

* `write_mano_model`: a MANO-format model file (MANO's field names and shapes: 778 vertices, 1,538 faces, 16
  joints, 10 shape and 135 pose blend shapes, 45 PCA components; a hand-like random template, not MANO's).
* `write_egodex_release`: EgoDex's layout — ``<part>/<task>/<i>.hdf5`` beside ``<i>.mp4`` (30 Hz); in the HDF5,
  ``camera/intrinsic`` (3 x 3), ``transforms/<joint>`` (N x 4 x 4, ARKit world frame: the camera, the body, 25
  joints per hand), ``confidences/<joint>`` (N), and the ``llm_description`` attribute; hands from the project's
  procedural hand at known joint angles.
* `write_hoi4d_release`: HOI4D's layout — ``HOI4D_release/<subject>/<H>/<C>/<N>/<S>/<s>/<T>/align_rgb/image.mp4``,
  ``Hand_pose/handpose_{right,left}_hand/<same path>/<frame>.pickle`` (``poseCoeff`` 48 = 3 global + 45 axis-angle,
  ``beta`` 10, ``trans`` 3, ``kps2D`` 21 x 2) and ``camera_params/<subject>/intrin.npy`` (3 x 3), with hands posed by
  the MANO file given, so that a converter's output can be compared with the truth field by field.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from gala_exp.geometry.hand import MANO_TIP_VERTEX_IDS
from gala_exp.hands.mano import MANO_PARENTS
from gala_exp.lerobot.video import encode_video

__all__ = ["ARKIT_HAND_JOINTS", "EGODEX_FPS", "HOI4D_FPS", "hoi4d_sequence_path", "write_egodex_from_video",
           "write_egodex_release",
           "write_hoi4d_release", "write_mano_model"]

HOI4D_FPS = 15.0
EGODEX_FPS = 30.0
#: ARKit's hand skeleton (Apple Vision Pro, EgoDex), without the side prefix ("left" / "right"): the wrist, the
#: thumb's four joints, and five per finger (metacarpal, knuckle, intermediate base, intermediate tip, tip)
ARKIT_HAND_JOINTS: tuple[str, ...] = (
    ("Hand", "ThumbKnuckle", "ThumbIntermediateBase", "ThumbIntermediateTip", "ThumbTip")
    + tuple(f"{f}Finger{j}" for f in ("Index", "Middle", "Ring", "Little")
            for j in ("Metacarpal", "Knuckle", "IntermediateBase", "IntermediateTip", "Tip"))
)
_ARKIT_CV = np.diag([1.0, -1.0, -1.0])  # ARKit's camera (x right, y up, z back) <-> OpenCV's (x right, y down, z fwd)


def _skeleton() -> tuple[np.ndarray, np.ndarray]:
    """A right hand's 16 rest joints (MANO order) and its five tip points, metres, fingers along +x, palm -y."""
    bases = {"index": (0.090, 0.0, 0.025), "middle": (0.095, 0.0, 0.0), "pinky": (0.078, 0.0, -0.038),
             "ring": (0.088, 0.0, -0.020), "thumb": (0.025, -0.01, 0.030)}
    dirs = {"thumb": np.array([0.7, -0.1, 0.7]) / np.linalg.norm([0.7, -0.1, 0.7])}
    bone = {"thumb": (0.035, 0.030, 0.028), "index": (0.040, 0.025, 0.022), "middle": (0.045, 0.028, 0.024),
            "ring": (0.042, 0.026, 0.022), "pinky": (0.033, 0.020, 0.018)}
    joints, tips = [np.zeros(3)], {}
    for finger in ("index", "middle", "pinky", "ring", "thumb"):
        d = dirs.get(finger, np.array([1.0, 0.0, 0.0]))
        p = np.array(bases[finger], dtype=np.float64)
        for k in range(3):
            joints.append(p.copy())
            p = p + bone[finger][k] * d
        tips[finger] = p
    return np.stack(joints), np.stack([tips[f] for f in ("thumb", "index", "middle", "ring", "pinky")])


def write_mano_model(path: str | Path, *, side: str = "right", seed: int = 0) -> Path:
    """Write a MANO-format model file (plain numpy arrays, J_regressor as scipy sparse, MANO's field names and
    shapes). The template is a hand-like cloud around a random-free skeleton, the blend shapes random: a stand-in
    for the licensed file, for tests and dry runs only."""
    import scipy.sparse

    rng = np.random.default_rng(seed)
    joints, tips = _skeleton()
    n = 778
    # vertices along the 15 bones (each joint to its child, the last to the tip) and over the palm
    segments = []
    chains = [(1, 2, 3), (4, 5, 6), (7, 8, 9), (10, 11, 12), (13, 14, 15)]
    tip_of = {0: 1, 1: 2, 2: 0, 3: 3, 4: 4}  # chain (index, middle, pinky, ring, thumb) -> tips' row
    for c, chain in enumerate(chains):
        for k, j in enumerate(chain):
            end = joints[chain[k + 1]] if k < 2 else tips[tip_of[c]]
            segments.append((j, joints[j], end))
    for c, chain in enumerate(chains):
        segments.append((0, joints[0], joints[chain[0]]))
    per = n // len(segments) + 1
    verts, owner = [], []
    for j, a, b in segments:
        s = rng.uniform(0, 1, per)[:, None]
        axis = b - a
        u = np.cross(axis, [0.0, 1.0, 0.0])
        u = u / (np.linalg.norm(u) + 1e-12)
        w = np.cross(axis / (np.linalg.norm(axis) + 1e-12), u)
        ang = rng.uniform(0, 2 * np.pi, per)[:, None]
        r = 0.008 + 0.002 * rng.standard_normal((per, 1))
        verts.append(a + s * axis + r * (np.cos(ang) * u + np.sin(ang) * w))
        owner.append(np.full(per, j))
    v = np.concatenate(verts)[:n]
    owner = np.concatenate(owner)[:n]
    perm = rng.permutation(n)
    v, owner = v[perm], owner[perm]
    v[list(MANO_TIP_VERTEX_IDS)] = tips
    owner[list(MANO_TIP_VERTEX_IDS)] = [15, 3, 6, 12, 9]
    if side == "left":
        v = v * np.array([1.0, 1.0, -1.0])
        joints = joints * np.array([1.0, 1.0, -1.0])
    weights = np.full((n, 16), 0.02 / 15)
    weights[np.arange(n), owner] = 0.98
    # J_regressor: each joint the mean of its 12 nearest template vertices (sparse, rows sum to 1)
    jr = np.zeros((16, n))
    for k in range(16):
        near = np.argsort(np.linalg.norm(v - joints[k], axis=1))[:12]
        jr[k, near] = 1.0 / 12
    # faces: each vertex with two of its near neighbours, 1,538 of them
    d = np.linalg.norm(v[:, None] - v[None], axis=-1)
    nn = np.argsort(d, axis=1)[:, 1:6]
    centres = rng.choice(n, 1538, replace=True)
    pick = np.stack([rng.choice(5, 2, replace=False) for _ in range(1538)])
    faces = np.stack([centres, nn[centres, pick[:, 0]], nn[centres, pick[:, 1]]], axis=1)
    comps = np.linalg.qr(rng.standard_normal((45, 45)))[0].T
    model = {
        "v_template": v,
        "shapedirs": 0.002 * rng.standard_normal((n, 3, 10)),
        "posedirs": 0.0005 * rng.standard_normal((n, 3, 135)),
        "J_regressor": scipy.sparse.csc_matrix(jr),
        "weights": weights,
        "kintree_table": np.array([[4294967295] + list(MANO_PARENTS[1:]), list(range(16))], dtype=np.int64),
        "f": faces.astype(np.uint32),
        "hands_components": comps,
        "hands_mean": 0.3 * rng.standard_normal(45),  # MANO's mean pose is a curled hand, tenths of a radian
        "hands_coeffs": rng.standard_normal((100, 45)),
        "bs_style": "lbs",
        "bs_type": "lrotmin",
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        pickle.dump(model, fh, protocol=2)
    return path


def hoi4d_sequence_path(subject: str, index: int) -> str:
    """A HOI4D sequence's relative path ``<subject>/H<h>/C<c>/N<n>/S<s>/s<k>/T<t>`` (HOI4D's naming)."""
    return f"{subject}/H1/C{1 + index % 3}/N{10 + index:02d}/S{100 + index}/s0{1 + index % 4}/T{1 + index % 2}"


def write_hoi4d_release(root: str | Path, mano_right, mano_left=None, *, sequences: int = 2, frames: int = 12,
                        image_size: tuple[int, int] = (96, 128), seed: int = 0, drop_left_frames: int = 3,
                        subject: str = "ZY20210800001") -> dict:
    """A small HOI4D release under `root` (the layout of the module docstring). Hands are posed with the given
    MANO layers (`gala_exp.hands.mano.ManoModel`), in the camera frame 0.4-0.6 m in front of it; the left hand is
    missing (no pickle) in the last `drop_left_frames` frames of each sequence, as HOI4D's one-hand sequences are.
    Returns the truth: {relative path: {"vertices": (T, 2, 778, 3), "keypoints": (T, 2, 21, 3), "valid": (T, 2),
    "intrinsics": (3, 3)}}."""
    import torch

    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = image_size
    # the intrinsics of HOI4D's 1920 x 1080 colour camera (focal ~1,000 px); the video itself is written at
    # `image_size`, a thumbnail, to keep fixtures small (the converter reads kps2D against the intrinsics only)
    k = np.array([[1000.0, 0.0, 960.0], [0.0, 1000.0, 540.0], [0.0, 0.0, 1.0]])
    cam_dir = root / "camera_params" / subject
    cam_dir.mkdir(parents=True, exist_ok=True)
    np.save(cam_dir / "intrin.npy", k)
    truth = {}
    for s in range(sequences):
        rel = hoi4d_sequence_path(subject, s)
        t = np.arange(frames)[:, None]
        out = {"vertices": np.zeros((frames, 2, 778, 3)), "keypoints": np.zeros((frames, 2, 21, 3)),
               "valid": np.zeros((frames, 2), dtype=bool), "intrinsics": k}
        for side, mano in ((1, mano_right), (0, mano_left)):
            if mano is None:
                continue
            go = rng.normal(0, 0.4, 3) + 0.02 * t * rng.normal(0, 1, 3)
            pose = rng.normal(0, 0.25, 45) + 0.01 * t * rng.normal(0, 1, 45)
            beta = rng.normal(0, 1, 10)
            trans = np.array([0.08 if side else -0.08, 0.02, 0.5]) + 0.003 * t * rng.normal(0, 1, 3)
            res = mano(torch.as_tensor(go), torch.as_tensor(pose), torch.as_tensor(np.repeat(beta[None], frames, 0)),
                       torch.as_tensor(trans))
            kp = res["keypoints"].numpy()
            uv = kp @ k.T
            uv = uv[..., :2] / uv[..., 2:]
            hand_dir = root / "Hand_pose" / f"handpose_{'right' if side else 'left'}_hand" / rel
            hand_dir.mkdir(parents=True, exist_ok=True)
            keep = frames if side else frames - drop_left_frames
            for f in range(keep):
                with open(hand_dir / f"{f}.pickle", "wb") as fh:
                    pickle.dump({"poseCoeff": np.concatenate([go[f], pose[f]]).astype(np.float32),
                                 "beta": beta.astype(np.float32), "trans": trans[f].astype(np.float32),
                                 "kps2D": uv[f].astype(np.float32)}, fh)
            out["vertices"][:keep, side] = res["vertices"].numpy()[:keep]
            out["keypoints"][:keep, side] = kp[:keep]
            out["valid"][:keep, side] = True
        video = np.zeros((frames, h, w, 3), dtype=np.uint8)
        video[:] = rng.integers(40, 200, 3, dtype=np.uint8)
        video[:, :, : w // 2, 0] += (np.arange(frames) * 5).astype(np.uint8)[:, None, None]
        vdir = root / "HOI4D_release" / rel / "align_rgb"
        vdir.mkdir(parents=True, exist_ok=True)
        encode_video(vdir / "image.mp4", video, HOI4D_FPS)
        truth[rel] = out
    return truth


def _openpose_from_arkit_positions(kp: np.ndarray) -> dict[str, np.ndarray]:
    """OpenPose-ordered (..., 21, 3) keypoints -> ARKit joint name (no side) -> position; the metacarpal joints
    (which OpenPose lacks) a third of the way from the wrist to the knuckle."""
    out = {"Hand": kp[..., 0, :], "ThumbKnuckle": kp[..., 1, :], "ThumbIntermediateBase": kp[..., 2, :],
           "ThumbIntermediateTip": kp[..., 3, :], "ThumbTip": kp[..., 4, :]}
    for i, f in enumerate(("Index", "Middle", "Ring", "Little")):
        b = 5 + 4 * i
        out[f"{f}FingerMetacarpal"] = kp[..., 0, :] + (kp[..., b, :] - kp[..., 0, :]) / 3
        for j, name in enumerate(("Knuckle", "IntermediateBase", "IntermediateTip", "Tip")):
            out[f"{f}Finger{name}"] = kp[..., b + j, :]
    return out


def _write_egodex_episode(ep_dir: Path, e: int, *, cam, joints, conf, k, task: str, video, fps: float, rng) -> None:
    """One EgoDex episode: <e>.hdf5 (camera intrinsic and transforms, the upper body's and the hands' joint
    transforms with their confidences, the task as ``llm_description``) beside <e>.mp4."""
    import h5py

    ep_dir.mkdir(parents=True, exist_ok=True)
    frames = len(cam)
    with h5py.File(ep_dir / f"{e}.hdf5", "w") as f:
        f.attrs["llm_description"] = task
        f.attrs["llm_type"] = "reversible"
        f.create_dataset("camera/intrinsic", data=np.asarray(k, np.float32))
        f.create_dataset("transforms/camera", data=np.asarray(cam, np.float32))
        for body in ("hip", "spine7", "neck1", "leftForearm", "rightForearm"):
            tf = np.tile(np.eye(4, dtype=np.float32), (frames, 1, 1))
            tf[:, :3, 3] = cam[:, :3, 3] + rng.normal(0, 0.3, 3)
            f.create_dataset(f"transforms/{body}", data=tf)
            f.create_dataset(f"confidences/{body}", data=np.ones(frames, dtype=np.float32))
        for name, p in joints.items():
            tf = np.tile(np.eye(4, dtype=np.float32), (frames, 1, 1))
            tf[:, :3, 3] = p
            f.create_dataset(f"transforms/{name}", data=tf)
            f.create_dataset(f"confidences/{name}", data=np.asarray(conf[name], np.float32))
    encode_video(ep_dir / f"{e}.mp4", video, fps)


def write_egodex_from_video(root: str | Path, frames: np.ndarray, keypoints: np.ndarray, valid: np.ndarray,
                            k: np.ndarray, *, fps: float, rel: str = "part1/rendered_hands/0",
                            task: str = "rendered hands", seed: int = 0) -> Path:
    """An EgoDex episode made from a video with hands in it and their true keypoints: ``frames`` (T, H, W, 3),
    ``keypoints`` (T, 2, 21, 3) in the OpenCV camera frame (slot 0 left), ``valid`` (T, 2), intrinsics ``k`` of
    these frames; the head camera fixed at ARKit's origin, a hand's joints at confidence 0.95 where valid and
    0.05 (untracked) elsewhere. Feeds the video route's converter a video whose hands its annotation knows
    (`gala_exp.prepare.video_hands`). Returns the episode's HDF5 path."""
    frames, keypoints, valid = np.asarray(frames), np.asarray(keypoints, float), np.asarray(valid, bool)
    T = len(frames)
    if keypoints.shape != (T, 2, 21, 3) or valid.shape != (T, 2):
        raise ValueError(f"keypoints must be ({T}, 2, 21, 3) and valid ({T}, 2), got {keypoints.shape}, {valid.shape}")
    joints, conf = {}, {}
    for h, prefix in enumerate(("left", "right")):
        for name, p in _openpose_from_arkit_positions(keypoints[:, h] @ _ARKIT_CV).items():
            joints[prefix + name] = p
            conf[prefix + name] = np.where(valid[:, h], 0.95, 0.05)
    root = Path(root)
    ep_dir, e = root / Path(rel).parent, int(Path(rel).name)
    _write_egodex_episode(ep_dir, e, cam=np.tile(np.eye(4), (T, 1, 1)), joints=joints, conf=conf, k=k, task=task,
                          video=frames, fps=fps, rng=np.random.default_rng(seed))
    return ep_dir / f"{e}.hdf5"


def write_egodex_release(root: str | Path, *, episodes: int = 2, frames: int = 12,
                         image_size: tuple[int, int] = (54, 96), seed: int = 0, part: str = "part1",
                         low_confidence_frames: int = 3) -> dict:
    """A small EgoDex release under `root` (the layout of the module docstring). Both hands are the project's
    procedural hand (`embodiments.procedural_hand`, scale 1.05) at drawn joint angles, 0.35-0.6 m in front of a
    moving head camera; the left hand's joints have confidence 0.05 in the last `low_confidence_frames` frames of
    each episode (ARKit's "not tracked"). Returns the truth per episode (relative path without suffix): keypoints
    (T, 2, 21, 3) and vertices (T, 2, 801, 3) in the OpenCV camera frame, valid (T, 2), q (T, 2, 20), the task."""
    from gala_exp.embodiments.procedural_hand import ProceduralHand

    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = image_size
    k = np.array([[736.6, 0.0, 960.0], [0.0, 736.6, 540.0], [0.0, 0.0, 1.0]])  # a 1920 x 1080 camera
    hands = {0: ProceduralHand("left"), 1: ProceduralHand("right")}
    tasks = ["add_remove_lid", "fold_towel", "stack_cups"]
    truth = {}
    for e in range(episodes):
        task = tasks[e % len(tasks)]
        rel = f"{part}/{task}/{e}"
        t = np.arange(frames)[:, None]
        out = {"keypoints": np.zeros((frames, 2, 21, 3)), "vertices": np.zeros((frames, 2, 801, 3)),
               "valid": np.ones((frames, 2), dtype=bool), "q": np.zeros((frames, 2, 20)),
               "task": f"{task.replace('_', ' ')}: episode {e}"}
        # the head camera in ARKit's world: a slow turn and drift
        from scipy.spatial.transform import Rotation

        cam = np.tile(np.eye(4), (frames, 1, 1))
        cam[:, :3, :3] = Rotation.from_rotvec(rng.normal(0, 0.2, 3) + 0.01 * t * rng.normal(0, 1, 3)).as_matrix()
        cam[:, :3, 3] = np.array([0.0, 1.5, 0.0]) + 0.005 * t * rng.normal(0, 1, 3)
        joints_world = {}
        for side, hand in hands.items():
            lo, hi = hand.joint_limits[:, 0], hand.joint_limits[:, 1]
            q = np.clip(lo + (hi - lo) * (rng.uniform(0.25, 0.6, 20) + 0.01 * t * rng.normal(0, 1, 20)), lo, hi)
            rot = Rotation.from_rotvec(rng.normal(0, 0.5, 3) + [np.pi / 2, 0, 0]
                                       + 0.02 * t * rng.normal(0, 1, 3)).as_matrix()
            pos = np.array([0.1 if side else -0.1, 0.05, 0.45]) + 0.004 * t * rng.normal(0, 1, 3)
            kp = pos[:, None] + 1.05 * hand.keypoints(q, (np.zeros((frames, 3)), rot))  # OpenCV camera frame
            verts, _ = hand.mesh(q, (np.zeros((frames, 3)), rot))
            out["keypoints"][:, side], out["vertices"][:, side] = kp, pos[:, None] + 1.05 * verts
            out["q"][:, side] = q
            arkit_cam = kp @ _ARKIT_CV  # the same points in ARKit's camera axes (diag: its own inverse)
            world = np.einsum("tij,tkj->tki", cam[:, :3, :3], arkit_cam) + cam[:, None, :3, 3]
            prefix = "left" if side == 0 else "right"
            for name, p in _openpose_from_arkit_positions(world).items():
                joints_world[prefix + name] = p
        out["valid"][frames - low_confidence_frames:, 0] = False
        conf = {name: np.full(frames, 0.95, dtype=np.float32) for name in joints_world}
        for name in conf:
            if name.startswith("left"):
                conf[name][frames - low_confidence_frames:] = 0.05
        video = np.zeros((frames, h, w, 3), dtype=np.uint8)
        video[:] = rng.integers(40, 200, 3, dtype=np.uint8)
        video[:, : h // 2, :, 1] += (np.arange(frames) * 4).astype(np.uint8)[:, None, None]
        _write_egodex_episode(root / part / task, e, cam=cam, joints=joints_world, conf=conf, k=k, task=out["task"],
                              video=video, fps=EGODEX_FPS, rng=rng)
        truth[rel] = out
    return truth
