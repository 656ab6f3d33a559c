"""The embedded mini corpus: four small mixed-embodiment LeRobot datasets the project renders itself.

::

    root/
      human/      LeRobot v3.0: ego_view video + task only (no state/action, as human data is), and the hand
                  sidecar (hands/: per frame and hand a capsule-hand mesh, 21 OpenPose keypoints, valid; camera
                  frame, OpenCV axes), written as a reconstructor would; meta/procedural_hand_pose.npz keeps the
                  generating pose, ground truth a reconstructor would not have: "episode_{i:06d}/joints" (T, 2, 20)
                  float32 (procedural_hand.JOINT_NAMES; axis 1 = left, right) and ".../wrist_pose" (T, 2, 7) world
                  xyz + wxyz quaternion
      robotiq/    LeRobot v3.0, DROID-like: Panda arm + Robotiq 2F-85, state/action 8-d float32 (7 arm joints +
                  gripper position in [0, 1]), exterior_1_left + wrist_left cameras, 15 fps
      gr1/        LeRobot v2.0 GR00T-style: GR1 arms + Fourier hands, 44-d float64 state/action in the
                  RoboCasa-GR1 layout (meta/modality.json), ego_view, annotation.human.* columns, 20 fps
      inspire/    LeRobot v3.0: Inspire right hand on a free wrist, the full-pose probe embodiment: 21-d float32
                  state/action = wrist position (3) + 6-d rotation (R[:, 0], R[:, 1]) + 12 finger joints, front
                  camera, 20 fps
      corpus.json         the manifest: seed, scale, code version, per-source figures; written last, atomically
      contact_sheet.png   a few labelled frames per source

Every frame is rendered by MuJoCo (offscreen, EGL or OSMesa) from robosuite's own models and the procedural hand
(`scenes.py`), posed from the very values the dataset stores: the state is cast to its stored dtype first, coupled
joints (Robotiq gripper position -> 6 joints, Fourier 6 actuated -> 11 joints) go through the embodiment registry's
`state_to_joints`, and the Inspire wrist is placed from the stored 6-d rotation after Gram-Schmidt, so vision and
the point clouds the training code computes from the state agree. Motions are minimum-jerk keyframe trajectories
(`motions.py`) of wrist/arm and fingers, one task per episode, deterministic per (seed, source, episode).

Completeness. A source is built in `root/.building-<name>-<pid>/` and renamed to `root/<name>/` only when its
writer, sidecar and `meta/mini_source.json` (the source's marker) are complete; `corpus.json` is written after all
sources. `ensure_corpus` reuses a corpus whose manifest matches (seed, scale, code version, spec hash) and whose
source markers match; otherwise it (re)builds exactly the sources whose markers are missing or stale, then writes
the manifest. A crash at any point leaves no half-written folder under a final name.

*Readings* (the appendix is silent): the probe split of `inspire` follows App. B's proportions over (t, t+k) pairs
with k = round(0.8 s * fps) (`gala_exp.data.splits.probe_split`); "every joint swept over most of its range" is
checked for the joints the geometry uses (end-effector joints and the human hand's 20 joints), over the range the
stored state can reach through `state_to_joints` (a Robotiq inner finger only ever spans [-0.8, 0] of its
[-0.8757, 0.8757] limits; arm joints move within a visible workspace, not over their full limits).
"""

from __future__ import annotations

import abc
import contextlib
import hashlib
import json
import logging
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gala_exp.data.mini import motions
from gala_exp.data.mini.motions import Task

log = logging.getLogger(__name__)

__all__ = [
    "CORPUS_VERSION",
    "MANIFEST",
    "SCALES",
    "SOURCES",
    "SourceSpec",
    "build_corpus",
    "contact_sheet",
    "ensure_corpus",
    "load_manifest",
    "make_mini_task",
    "select_gl_backend",
]

#: Bump when the generated content changes: a corpus built by another version is rebuilt.
CORPUS_VERSION = "1"
MANIFEST = "corpus.json"
SOURCE_MARKER = "meta/mini_source.json"
HUMAN_POSE_FILE = "meta/procedural_hand_pose.npz"
#: Source order; also each source's id in the per-episode seeds.
SOURCES: tuple[str, ...] = ("human", "robotiq", "gr1", "inspire")
FPS = {"human": 20.0, "robotiq": 15.0, "gr1": 20.0, "inspire": 20.0}


@dataclass(frozen=True)
class SourceSpec:
    """How much of one source to make: episodes, frames per episode (inclusive range) and image size (H, W)."""

    episodes: int
    frames: tuple[int, int]
    image: tuple[int, int] = (128, 128)


#: Corpus sizes. "default" meets the budgets (>= 32 episodes and >= 4 tasks per source, >= 400 probe test pairs
#: for inspire, <= 100 MB, <= 6 min on 2 cores; measured: 13.9k frames, 31 MB, ~100 s on 2 busy cores); "tiny"
#: (4 episodes of 20-26 frames per source, 96x96) is for fast tests.
SCALES: dict[str, dict[str, SourceSpec]] = {
    "default": {
        "human": SourceSpec(36, (48, 64)),
        "robotiq": SourceSpec(40, (48, 60)),
        "gr1": SourceSpec(40, (56, 72)),
        "inspire": SourceSpec(72, (64, 80)),
    },
    # >= 4 episodes per source: a probe split needs 3 (train/val/test) and stage 1 keeps 2 for validation.
    "tiny": {name: SourceSpec(4, (20, 26), (96, 96)) for name in SOURCES},
}


def _spec_hash(name: str, spec: SourceSpec, seed: int) -> str:
    text = json.dumps({"version": CORPUS_VERSION, "source": name, "spec": asdict(spec), "seed": int(seed)},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _rng(seed: int, name: str, episode: int) -> np.random.Generator:
    """The generator of one episode: a function of (seed, source, episode) only, so workers can't perturb it."""
    return np.random.default_rng([int(seed), SOURCES.index(name), int(episode)])


# ---------------------------------------------------------------------------------------------------------------
# Shared helpers
# ---------------------------------------------------------------------------------------------------------------


def _next_state(state: np.ndarray) -> np.ndarray:
    """Action = the next frame's state (the joint targets a position controller tracks); the last repeats."""
    return np.concatenate([state[1:], state[-1:]], axis=0)


def _gram_schmidt(r6: np.ndarray) -> np.ndarray:
    """(..., 6) [R[:, 0], R[:, 1]] -> (..., 3, 3), as `embodiments.inspire.rotation_6d_to_matrix` (float64)."""
    a1, a2 = r6[..., 0:3].astype(np.float64), r6[..., 3:6].astype(np.float64)
    b1 = a1 / np.linalg.norm(a1, axis=-1, keepdims=True)
    b2 = a2 - (b1 * a2).sum(-1, keepdims=True) * b1
    b2 /= np.linalg.norm(b2, axis=-1, keepdims=True)
    return np.stack([b1, b2, np.cross(b1, b2)], axis=-1)


def _quat_wxyz(rot: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    return np.array([w, x, y, z])


def _random_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A rotation about a uniformly random axis by an angle uniform in [0, max_deg] degrees."""
    from scipy.spatial.transform import Rotation

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * np.radians(rng.uniform(0.0, max_deg))).as_matrix()


def _rot(axis: str, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def _in_view(scene, key: str, points: np.ndarray, margin: float = 0.06) -> bool:
    """All `points` (N, 3) project inside camera `key`'s image, `margin` (fraction) away from the borders."""
    uv, depth = scene.project(key, points)
    h, w = scene.height, scene.width
    return bool(np.all(depth > 0.05) and np.all(uv[:, 0] > margin * w) and np.all(uv[:, 0] < (1 - margin) * w)
                and np.all(uv[:, 1] > margin * h) and np.all(uv[:, 1] < (1 - margin) * h))


def _closure_keys(task: Task, times: np.ndarray, rng: np.random.Generator, jitter: float = 0.08) -> np.ndarray:
    """(K, 6) closure keyframes of `task`'s program."""
    if len(times) != len(task.program):
        raise ValueError(f"task {task.name!r}: {len(task.program)} program steps for {len(times)} keyframes")
    return np.stack([motions.posture(p, rng, jitter) for p in task.program])


def _idle_keys(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 6) closure keyframes of a relaxed, idle hand: mostly open, drifting."""
    return np.clip(rng.uniform(0.0, 0.35, size=(n, 6)), 0.0, 1.0)


# ---------------------------------------------------------------------------------------------------------------
# Sources
# ---------------------------------------------------------------------------------------------------------------


class _Source(abc.ABC):
    """One source: its scene, features and the generator of one episode (subclasses below)."""

    name: str = ""
    version: str = "v3.0"
    robot_type: str | None = None

    def __init__(self, spec: SourceSpec):
        self.spec = spec
        self.fps = FPS[self.name]
        self.scene = None

    # -- to implement ------------------------------------------------------------------------------------------
    @abc.abstractmethod
    def tasks(self) -> list[Task]:
        """The source's tasks."""

    @abc.abstractmethod
    def features(self) -> dict[str, dict]:
        """LeRobot feature specs of the source's columns and videos."""

    @abc.abstractmethod
    def episode(self, rng: np.random.Generator, task: Task, n: int) -> dict[str, Any]:
        """-> {"frames": {...}, "videos": {...}, "task": str, optional "annotations", "hands", "pose"}."""

    # -- shared ------------------------------------------------------------------------------------------------
    def setup(self) -> None:
        from gala_exp.data.mini.scenes import SCENE_BUILDERS

        self.scene = SCENE_BUILDERS[self.name](self.spec.image)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None

    def writer_kwargs(self) -> dict:
        return {}

    def _video_feature(self) -> dict:
        h, w = self.spec.image
        return {"dtype": "video", "shape": [h, w, 3], "names": ["height", "width", "channel"]}

    def _render(self, keys: Sequence[str], videos: dict[str, list]) -> None:
        self.scene.forward()
        for k in keys:
            videos[k].append(self.scene.render(k))

    def _ee_joint_groups(self, emb) -> dict[str, list[str]]:
        """Scene joint names of each end effector, in the registry's `joint_names` order (robosuite's prefix)."""
        out = {}
        for side in [s for s in emb.sides if s in self.scene.prefixes]:  # the hands this scene has
            ee = emb.end_effector(side)
            names = [self.scene.prefixes[side] + n for n in ee.joint_names]
            missing = [n for n in names if n not in self.scene.joints[side]]
            if missing:
                raise KeyError(f"{self.name}: registry joints {missing} are not in the scene's {side} hand "
                               f"{self.scene.joints[side]}")
            out[side] = names
        return out


class _Robotiq(_Source):
    """Panda + Robotiq 2F-85 (DROID-like); state = 7 arm joints + gripper position in [0, 1]."""

    name = "robotiq"
    robot_type = "panda_robotiq_2f85"
    HOME = np.array([0.0, np.pi / 16, 0.0, -np.pi / 2 - np.pi / 3, 0.0, np.pi - 0.2, np.pi / 4])  # robosuite's
    SPAN = np.array([0.55, 0.30, 0.45, 0.40, 0.90, 0.45, 1.40])  # keyframe offsets: a visible workspace
    NAMES = [f"joint_{i}" for i in range(7)] + ["gripper_position"]

    def setup(self) -> None:
        super().setup()
        from gala_exp import embodiments
        from gala_exp.data.mini.scenes import ROBOTIQ_CAMERAS

        self.emb = embodiments.get("robotiq_2f85")
        self.cams = ROBOTIQ_CAMERAS
        self._fingers = self._ee_joint_groups(self.emb)["right"]
        self.scene.add_joints("gripper", self._fingers)
        lim = np.array([self.scene.model.joint(n).range for n in self.scene.joints["arm"]])
        self._arm_lo, self._arm_hi = lim[:, 0], lim[:, 1]
        self._check_bodies = _bodies_under(self.scene, self.scene.roots["right"])

    def tasks(self) -> list[Task]:
        return [
            Task("grasp", "pick up the red cube", ("open", "open", "grasp", "grasp", "grasp"), "reach"),
            Task("release", "put the cube on the green target", ("grasp", "grasp", "open", "open"), "reach"),
            Task("open_close", "open and close the gripper", ("open", "fist", "open", "fist", "open"), "still"),
            Task("push", "push the blue ball with the closed gripper", ("fist", "fist", "fist", "fist"), "reach"),
            Task("close", "close the gripper", ("open", "open", "fist", "fist"), "still"),
        ]

    def features(self) -> dict[str, dict]:
        f = {k: self._video_feature() for k in self.cams}
        f["observation.state"] = {"dtype": "float32", "shape": [8], "names": list(self.NAMES)}
        f["action"] = {"dtype": "float32", "shape": [8], "names": list(self.NAMES)}
        return f

    def _gripper_state(self, g: float):
        import torch

        s = torch.zeros(1, 8, dtype=torch.float64)
        s[0, 7] = float(g)
        return self.emb.state_to_joints(s)["right"][0].numpy()

    def _arm_key(self, rng, still: bool, prev: np.ndarray | None) -> np.ndarray:
        scene, key = self.scene, self.cams[0]
        for _ in range(40):
            span = self.SPAN * (0.3 if still else 1.0)
            base = self.HOME if prev is None or not still else prev
            q = np.clip(base + rng.uniform(-span, span), self._arm_lo + 0.05, self._arm_hi - 0.05)
            scene.set_joints("arm", q)
            scene.set_joints("gripper", self._gripper_state(0.5))
            scene.forward()
            pts = scene.data.xpos[self._check_bodies]
            if _in_view(scene, key, pts, 0.08) and pts[:, 2].min() > 0.84:  # above the table top (0.80)
                return q
        return self.HOME.copy()

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        g_keys = _closure_keys(task, times, rng)[:, :4].mean(axis=1, keepdims=True)  # mean finger closure
        arm_keys, prev = [], None
        for _ in range(k):
            prev = self._arm_key(rng, task.wrist == "still", prev)
            arm_keys.append(prev)
        state = np.concatenate([motions.interpolate(times, np.stack(arm_keys), n),
                                np.clip(motions.interpolate(times, g_keys, n), 0.0, 1.0)], axis=1)
        state = state.astype(np.float32)  # render exactly what is stored
        import torch

        fingers = self.emb.state_to_joints(torch.from_numpy(state.astype(np.float64)))["right"].numpy()
        videos = {c: [] for c in self.cams}
        for t in range(n):
            self.scene.set_joints("arm", state[t, :7].astype(np.float64))
            self.scene.set_joints("gripper", fingers[t])
            self._render(self.cams, videos)
        return {"frames": {"observation.state": state, "action": _next_state(state)},
                "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction}


def _bodies_under(scene, root_body: str) -> np.ndarray:
    """(n,) int64 ids of `root_body` and every body below it in the compiled scene (some bodies are unnamed)."""
    m = scene.model
    root = m.body(root_body).id
    out = []
    for b in range(m.nbody):
        p = b
        while p not in (0, root):
            p = int(m.body_parentid[p])
        if p == root:
            out.append(b)
    return np.array(out, dtype=np.int64)


class _GR1(_Source):
    """GR1 arms + Fourier hands, bimanual; GR00T's 44-d layout (float64), v2.0 with modality.json."""

    name = "gr1"
    version = "v2.0"
    robot_type = "GR1ArmsOnly"
    #: GR00T / RoboCasa-GR1 modality.json: slices of the 44-d state and action.
    GROUPS = {"left_arm": (0, 7), "left_hand": (7, 13), "left_leg": (13, 19), "neck": (19, 22),
              "right_arm": (22, 29), "right_hand": (29, 35), "right_leg": (35, 41), "waist": (41, 44)}
    #: [shoulder pitch, roll, yaw, elbow pitch, wrist yaw, roll, pitch]: hands in front of the chest.
    NOMINAL = {"right": np.array([-0.25, -0.20, 0.10, -1.45, 0.0, 0.0, 0.0]),
               "left": np.array([-0.25, 0.20, -0.10, -1.45, 0.0, 0.0, 0.0])}
    SPAN = np.array([0.40, 0.25, 0.40, 0.45, 1.20, 0.70, 0.60])
    WAVE = {"right": np.array([-0.75, -0.45, 0.0, -1.75, 0.0, 0.0, 0.0]),
            "left": np.array([-0.75, 0.45, 0.0, -1.75, 0.0, 0.0, 0.0])}

    def setup(self) -> None:
        super().setup()
        from gala_exp import embodiments
        from gala_exp.data.mini.scenes import GR1_CAMERAS
        from gala_exp.embodiments.fourier import ACTUATED_TO_JOINT

        self.emb = embodiments.get("gr1_fourier")
        self.cams = GR1_CAMERAS
        groups = self._ee_joint_groups(self.emb)
        m = self.scene.model
        self._act_lo, self._act_hi, self._arm_lim = {}, {}, {}
        for side in ("left", "right"):
            self.scene.add_joints(f"{side}_fingers", groups[side])
            lim = np.array([m.joint(n).range for n in groups[side]])  # (11, 2), MuJoCo's (radian) limits
            amap = np.array(ACTUATED_TO_JOINT)
            # Each actuated value drives several joints: keep it inside every driven joint's limits.
            self._act_lo[side] = np.array([lim[amap == a, 0].max() for a in range(6)])
            self._act_hi[side] = np.array([lim[amap == a, 1].min() for a in range(6)])
            self._arm_lim[side] = np.array([m.joint(n).range for n in self.scene.joints[f"{side}_arm"]])
        self._check = {s: _bodies_under(self.scene, self.scene.roots[s]) for s in ("left", "right")}

    def tasks(self) -> list[Task]:
        return [
            Task("grasp_right", "pick up the red can with the right hand", ("open", "open", "grasp", "grasp", "grasp")),
            Task("pinch_left", "pinch the yellow ball with the left hand", ("open", "pinch", "pinch", "open", "pinch")),
            Task("point_right", "point at the blue plate with the right hand", ("open", "point", "point", "point",
                                                                                "open"), "point"),
            Task("wave_left", "wave with the left hand", ("open",) * 5, "wave"),
            Task("open_close", "open and close both hands", ("open", "fist", "open", "fist", "open"), "still"),
            Task("release_both", "release the objects with both hands", ("fist", "grasp", "open", "open"), "reach"),
        ]

    def features(self) -> dict[str, dict]:
        names = [f"motor_{i}" for i in range(44)]
        scalar = {"shape": [1]}
        return {
            "observation.images.ego_view": self._video_feature(),
            "observation.state": {"dtype": "float64", "shape": [44], "names": names},
            "action": {"dtype": "float64", "shape": [44], "names": list(names)},
            "timestamp": {"dtype": "float64", **scalar},
            "annotation.human.action.task_description": {"dtype": "int64", **scalar},
            "task_index": {"dtype": "int64", **scalar},
            "annotation.human.validity": {"dtype": "int64", **scalar},
            "episode_index": {"dtype": "int64", **scalar},
            "index": {"dtype": "int64", **scalar},
            "next.reward": {"dtype": "float64", **scalar},
            "next.done": {"dtype": "bool", **scalar},
        }

    def writer_kwargs(self) -> dict:
        modality = {
            "state": {g: {"start": a, "end": b} for g, (a, b) in self.GROUPS.items()},
            "action": {g: {"start": a, "end": b} for g, (a, b) in self.GROUPS.items()},
            "video": {"ego_view": {"original_key": "observation.images.ego_view"}},
            "annotation": {"human.action.task_description": {}, "human.validity": {}},
        }
        return {"modality": modality, "default_features": ("timestamp", "episode_index", "index", "task_index")}

    def _active(self, task: Task) -> tuple[str, ...]:
        if task.name.endswith("_right"):
            return ("right",)
        if task.name.endswith("_left"):
            return ("left",)
        return ("left", "right")

    def _arm_keys(self, rng, side: str, task: Task, k: int, active: bool) -> np.ndarray:
        scene = self.scene
        out = []
        for i in range(k):
            wave = active and task.wrist == "wave"
            for _ in range(40):
                base = self.WAVE[side] if wave else self.NOMINAL[side]
                span = self.SPAN * (0.35 if (task.wrist == "still" or not active or wave) else 1.0)
                q = base + rng.uniform(-span, span)
                if wave:  # rock the hand about the forearm, alternating keyframes
                    q[5] = (0.6 + 0.3 * rng.uniform()) * (1.0 if i % 2 else -1.0)
                lim = self._arm_lim[side]
                q = np.clip(q, lim[:, 0] + 0.02, lim[:, 1] - 0.02)
                scene.set_joints(f"{side}_arm", q)
                scene.forward()
                pts = scene.data.xpos[self._check[side]]
                if _in_view(scene, self.cams[0], pts, 0.04) and pts[:, 2].min() > 1.0:  # table top at 0.98
                    break
            else:
                q = self.NOMINAL[side].copy()
            out.append(q)
        return np.stack(out)

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        active = self._active(task)
        state = np.zeros((n, 44))
        # Both arms start at the nominal pose so the keyframe search sees the other arm where it will be.
        for side in ("left", "right"):
            self.scene.set_joints(f"{side}_arm", self.NOMINAL[side])
        for side in ("left", "right"):
            is_active = side in active
            arm = self._arm_keys(rng, side, task, k, is_active)
            u = _closure_keys(task, times, rng) if is_active else _idle_keys(k, rng)
            hand = self._act_lo[side] + motions.interpolate(times, u, n) * (self._act_hi[side] - self._act_lo[side])
            a0, a1 = self.GROUPS[f"{side}_arm"]
            h0, h1 = self.GROUPS[f"{side}_hand"]
            state[:, a0:a1] = motions.interpolate(times, arm, n)
            state[:, h0:h1] = hand
        import torch

        joints = self.emb.state_to_joints(torch.from_numpy(state))
        videos = {c: [] for c in self.cams}
        for t in range(n):
            for side in ("left", "right"):
                a0, a1 = self.GROUPS[f"{side}_arm"]
                self.scene.set_joints(f"{side}_arm", state[t, a0:a1])
                self.scene.set_joints(f"{side}_fingers", joints[side][t].numpy())
            self._render(self.cams, videos)
        reward = np.zeros(n)
        reward[-1] = 1.0
        done = np.zeros(n, dtype=bool)
        done[-1] = True
        frames = {"observation.state": state, "action": _next_state(state), "timestamp": np.arange(n) / self.fps,
                  "next.reward": reward, "next.done": done}
        return {"frames": frames, "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction,
                "annotations": {"annotation.human.action.task_description": task.instruction,
                                "annotation.human.validity": "valid"}}


class _Inspire(_Source):
    """Inspire right hand on a free-floating wrist: the full-pose probe embodiment (21-d state)."""

    name = "inspire"
    robot_type = "inspire_right_free_wrist"
    #: closure DoF driving each of the 12 joints (MJCF order: thumb 1, 2, middle, distal, then 2 per finger).
    JOINT_DOF = (5, 4, 4, 4, 3, 3, 2, 2, 1, 1, 0, 0)
    POS_SPAN = np.array([0.06, 0.10, 0.07])

    def setup(self) -> None:
        super().setup()
        from scipy.spatial.transform import Rotation

        from gala_exp import embodiments
        from gala_exp.data.mini.scenes import INSPIRE_CAMERAS, INSPIRE_WORKSPACE_CENTER

        self.emb = embodiments.get("inspire")
        self.cams = INSPIRE_CAMERAS
        ee = self.emb.end_effector("right")
        self.joint_names = list(ee.joint_names)
        self.scene.add_joints("fingers", self._ee_joint_groups(self.emb)["right"])
        m = self.scene.model
        lim = np.array([m.joint(n).range for n in self.scene.joints["fingers"]])
        self._lo, self._hi = lim[:, 0], lim[:, 1]
        self._center = np.asarray(INSPIRE_WORKSPACE_CENTER, dtype=np.float64)
        # Free body -> hand root: the root body's fixed offset inside the free body (robosuite's hand quat).
        root = m.body(self.scene.roots["right"])
        w, x, y, z = root.quat
        self._root_rot = Rotation.from_quat([x, y, z, w]).as_matrix()
        self._root_pos = np.array(root.pos, dtype=np.float64)
        # Base orientation: fingers up (+z world), palm towards the camera (+x world), from the registry's
        # canonical frame (fingers +y, palm +z on a right hand): world_from_root maps those root axes there.
        rc = self.emb.canonical_rotation["right"].double().numpy()  # canonical = rc @ root
        f_root, n_root = rc[1], rc[2]
        src = np.stack([f_root, n_root, np.cross(f_root, n_root)], axis=1)
        dst = np.stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], np.cross([0.0, 0.0, 1.0], [1.0, 0.0, 0.0])], axis=1)
        self._base = dst @ src.T
        self._check = _bodies_under(self.scene, self.scene.roots["right"])

    def tasks(self) -> list[Task]:
        return motions.tasks_for("inspire", ["grasp", "release", "pinch", "point", "wave", "open_close"],
                                 {"obj": "red ball", "small": "green block", "target": "red ball"})

    def features(self) -> dict[str, dict]:
        names = ["wrist_x", "wrist_y", "wrist_z", "rot_r00", "rot_r10", "rot_r20", "rot_r01", "rot_r11", "rot_r21"]
        names += list(self.joint_names)
        return {"observation.images.front": self._video_feature(),
                "observation.state": {"dtype": "float32", "shape": [21], "names": names},
                "action": {"dtype": "float32", "shape": [21], "names": list(names)}}

    def set_root_pose(self, p: np.ndarray, rot: np.ndarray) -> None:
        """Place the free joint so the hand's root body has world pose (p, rot)."""
        free_rot = rot @ self._root_rot.T
        self.scene.set_free("right", p - free_rot @ self._root_pos, _quat_wxyz(free_rot))

    def _wrist_keys(self, rng, task: Task, k: int) -> tuple[np.ndarray, np.ndarray]:
        pos, rots = [], []
        for i in range(k):
            for _ in range(40):
                scale = 0.4 if task.wrist == "still" else 1.0
                p = self._center + rng.uniform(-1, 1, 3) * self.POS_SPAN * scale
                if task.wrist == "wave":
                    r = _rot("z", (28 + 12 * rng.uniform()) * (1 if i % 2 else -1)) @ _random_rotation(rng, 15)
                elif task.wrist == "point":  # fingers towards the camera's side and down, at the target
                    r = _rot("y", 35 + 20 * rng.uniform()) @ _random_rotation(rng, 25)
                elif task.name in ("grasp", "release", "pinch"):  # palm turning down towards the table
                    r = _rot("y", 20 + 45 * rng.uniform()) @ _random_rotation(rng, 30)
                else:
                    r = _random_rotation(rng, 40 * scale)
                rot = r @ self._base
                self.set_root_pose(p, rot)
                self.scene.forward()
                pts = self.scene.data.xpos[self._check]
                if _in_view(self.scene, self.cams[0], pts, 0.05):
                    break
            else:
                p, rot = self._center.copy(), self._base.copy()
            pos.append(p)
            rots.append(rot)
        return np.stack(pos), np.stack(rots)

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        u = _closure_keys(task, times, rng)[:, list(self.JOINT_DOF)]  # (K, 12)
        u = np.clip(u + rng.uniform(-0.08, 0.08, size=u.shape), 0.0, 1.0)  # the 12 joints are recorded
        fingers = self._lo + motions.interpolate(times, u, n) * (self._hi - self._lo)
        pos_k, rot_k = self._wrist_keys(rng, task, k)
        pos = motions.interpolate(times, pos_k, n)
        rot = motions.interpolate_rotations(times, rot_k, n)
        state = np.concatenate([pos, motions.rot6d(rot), fingers], axis=1).astype(np.float32)
        rot_r = _gram_schmidt(state[:, 3:9])  # the rotation the stored 6-d decodes to: render that one
        videos = {c: [] for c in self.cams}
        for t in range(n):
            self.set_root_pose(state[t, :3].astype(np.float64), rot_r[t])
            self.scene.set_joints("fingers", state[t, 9:].astype(np.float64))
            self._render(self.cams, videos)
        return {"frames": {"observation.state": state, "action": _next_state(state)},
                "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction}


class _Human(_Source):
    """Two procedural human hands seen by an egocentric camera; video + task, and the hand sidecar."""

    name = "human"
    robot_type = None
    #: closure DoF of each procedural-hand joint (procedural_hand.JOINT_NAMES order); -1 = abduction (spread).
    #: thumb: cmc_flex <- bend, cmc_abd <- rotation, mcp/ip <- bend; fingers: abd, mcp_flex, pip, dip.
    JOINT_DOF = (4, 5, 4, 4) + tuple(x for d in (3, 2, 1, 0) for x in (-1, d, d, d))
    CENTER = {"right": np.array([0.32, -0.10, 0.88]), "left": np.array([0.32, 0.10, 0.88])}
    POS_SPAN = np.array([0.07, 0.06, 0.05])

    def setup(self) -> None:
        super().setup()
        from gala_exp.data.mini.procedural_hand import ProceduralHand
        from gala_exp.data.mini.scenes import HUMAN_CAMERAS

        self.cams = HUMAN_CAMERAS
        self.hands = {s: ProceduralHand(s) for s in ("left", "right")}
        # The sidecar stores one topology for both hands: the right hand's faces. The left hand is its mirror image,
        # so the same triangles wind the other way on it (its own faces are these reversed) — as with a MANO left
        # hand made by mirroring; area-weighted sampling and Chamfer distances do not depend on winding.
        self.faces = self.hands["right"].faces
        if not np.array_equal(self.hands["left"].faces, self.faces[:, ::-1]):
            raise RuntimeError("procedural hands: the left mesh must be the right one mirrored (faces reversed)")
        # Palm down, fingers forward (+x world): the hand frame's +y (fingers) -> world +x.
        self._base = _rot("z", -90.0)

    def tasks(self) -> list[Task]:
        return motions.tasks_for("human", ["grasp", "release", "pinch", "point", "wave", "open_close"],
                                 {"obj": "red ball", "small": "yellow block", "target": "green target"})

    def features(self) -> dict[str, dict]:
        return {self.cams[0]: self._video_feature()}

    def _q(self, side: str, u: np.ndarray, spread: np.ndarray) -> np.ndarray:
        """(T, 6) closure + (T,) spread in [0, 1] -> (T, 20) joint angles inside the hand's limits."""
        lim = self.hands[side].joint_limits
        dof = np.array(self.JOINT_DOF)
        frac = np.where(dof[None] >= 0, u[:, np.maximum(dof, 0)], spread[:, None])
        return lim[:, 0] + frac * (lim[:, 1] - lim[:, 0])

    def _wrist_keys(self, rng, side: str, task: Task, k: int, active: bool, exit_at: int | None):
        pos, rots = [], []
        for i in range(k):
            scale = 1.0 if active and task.wrist != "still" else 0.45
            p = self.CENTER[side] + rng.uniform(-1, 1, 3) * self.POS_SPAN * scale
            if active and task.wrist == "wave":  # fingers up, rocking about the vertical
                r = _rot("z", (25 + 10 * rng.uniform()) * (1 if i % 2 else -1)) @ _rot("y", -70) @ \
                    _random_rotation(rng, 10)
                p = p + np.array([0.0, 0.0, 0.06])
            elif active and task.wrist == "point":
                r = _rot("y", 20 + 15 * rng.uniform()) @ _random_rotation(rng, 15)
            else:
                r = _random_rotation(rng, 30 * scale)
            if exit_at is not None and i == exit_at:  # this hand leaves the view sideways and comes back
                p = p + np.array([0.0, 0.55 if side == "left" else -0.55, 0.0])
            pos.append(p)
            rots.append(r @ self._base)
        return np.stack(pos), np.stack(rots)

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        active = ("left", "right") if task.name == "open_close" else (("right",) if rng.uniform() < 0.6 else ("left",))
        exit_side = rng.choice(["left", "right"]) if rng.uniform() < 0.3 else None
        scene = self.scene
        ext, key = scene.extrinsics(self.cams[0]), self.cams[0]  # fixed camera: one world -> camera transform
        kp_cam = np.zeros((n, 2, 21, 3), dtype=np.float32)
        verts_cam = np.zeros((n, 2, self.hands["left"].num_vertices, 3), dtype=np.float32)
        valid = np.zeros((n, 2), dtype=bool)
        poses, qs = np.zeros((n, 2, 7)), np.zeros((n, 2, 20))
        for h, side in enumerate(("left", "right")):
            is_active = side in active
            exit_at = int(rng.integers(1, k - 1)) if exit_side == side else None
            pos_k, rot_k = self._wrist_keys(rng, side, task, k, is_active, exit_at)
            u = _closure_keys(task, times, rng) if is_active else _idle_keys(k, rng)
            spread_k = rng.uniform(0.0, 1.0, size=(k, 1)) if is_active else rng.uniform(0.3, 0.7, size=(k, 1))
            q = self._q(side, motions.interpolate(times, u, n), motions.interpolate(times, spread_k, n)[:, 0])
            pos = motions.interpolate(times, pos_k, n)
            rot = motions.interpolate_rotations(times, rot_k, n)
            hand = self.hands[side]
            kp = hand.keypoints(q, (pos, rot))  # (n, 21, 3) world
            verts, _ = hand.mesh(q, (pos, rot))
            kp_cam[:, h] = kp @ ext[:3, :3].T + ext[:3, 3]
            verts_cam[:, h] = verts.astype(np.float64) @ ext[:3, :3].T + ext[:3, 3]
            # A detector finds a hand when most of it is in the image; and it misses now and then.
            uv, depth = scene.project(key, kp.reshape(-1, 3))
            uv, depth = uv.reshape(n, 21, 2), depth.reshape(n, 21)
            inside = (depth > 0.05) & (uv[..., 0] >= 0) & (uv[..., 0] < scene.width) & (uv[..., 1] >= 0) \
                & (uv[..., 1] < scene.height)
            valid[:, h] = inside.sum(axis=1) >= 16
            if rng.uniform() < 0.3:
                start = int(rng.integers(0, max(1, n - 6)))
                valid[start:start + int(rng.integers(2, 6)), h] = False
            poses[:, h, :3] = pos
            poses[:, h, 3:] = np.stack([_quat_wxyz(r) for r in rot])
            qs[:, h] = q
        videos = {c: [] for c in self.cams}
        for t in range(n):
            for h, side in enumerate(("left", "right")):
                self.hands[side].set_qpos(scene.model, scene.data, qs[t, h], poses[t, h, :3], poses[t, h, 3:],
                                          name_prefix=f"{side}_")
            self._render(self.cams, videos)
        return {"frames": {}, "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction,
                "hands": (verts_cam, kp_cam, valid),
                "pose": {"joints": qs.astype(np.float32), "wrist_pose": poses.astype(np.float32)}}


_SOURCE_CLASSES = {"human": _Human, "robotiq": _Robotiq, "gr1": _GR1, "inspire": _Inspire}


# ---------------------------------------------------------------------------------------------------------------
# Building one source (runs in a worker process)
# ---------------------------------------------------------------------------------------------------------------


def _dir_bytes(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _task_order(seed: int, name: str, n_episodes: int, n_tasks: int) -> np.ndarray:
    """Balanced task ids: each block of n_tasks episodes holds every task once, in a seeded order."""
    rng = np.random.default_rng([int(seed), SOURCES.index(name), 1_000_003])
    blocks = [rng.permutation(n_tasks) for _ in range((n_episodes + n_tasks - 1) // n_tasks)]
    return np.concatenate(blocks)[:n_episodes]


def _build_source(name: str, root: str, seed: int, scale: str, progress: bool, position: int = 0) -> dict:
    """Render and write one source into `root/<name>` (via a temporary folder). Returns its figures."""
    from tqdm.auto import tqdm

    from gala_exp.data.hands import HandSidecarWriter
    from gala_exp.data.lerobot import LeRobotWriter

    start = time.time()
    spec = SCALES[scale][name]
    root = Path(root)
    final = root / name
    tmp = root / f".building-{name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    src = _SOURCE_CLASSES[name](spec)
    src.setup()
    tasks = src.tasks()
    order = _task_order(seed, name, spec.episodes, len(tasks))
    writer = LeRobotWriter.create(tmp, fps=src.fps, features=src.features(), robot_type=src.robot_type,
                                  version=src.version, show_progress=False, total_episodes=spec.episodes,
                                  **src.writer_kwargs())
    sidecar = None
    if name == "human":
        sidecar = HandSidecarWriter(tmp, src.faces, topology="procedural_capsule_hand", frame="camera",
                                    source="gala_exp.data.mini.procedural_hand (synthetic reconstruction)")
    poses: dict[str, np.ndarray] = {}
    frames = 0
    bar = tqdm(total=spec.episodes, desc=f"mini/{name}", unit="ep", position=position, leave=True,
               disable=not progress, dynamic_ncols=True)
    try:
        for ep in range(spec.episodes):
            rng = _rng(seed, name, ep)
            n = int(rng.integers(spec.frames[0], spec.frames[1] + 1))
            out = src.episode(rng, tasks[int(order[ep])], n)
            idx = writer.add_episode(out["frames"], out["videos"], task=out["task"],
                                     annotations=out.get("annotations"))
            if sidecar is not None:
                sidecar.write_episode(idx, *out["hands"])
                for k, v in out["pose"].items():
                    poses[f"episode_{idx:06d}/{k}"] = v
            frames += n
            bar.update(1)
        writer.finalize()
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        bar.close()
        src.close()
    if poses:
        np.savez_compressed(tmp / HUMAN_POSE_FILE, **poses)
    stats = {
        "source": name, "seed": int(seed), "scale": scale, "corpus_version": CORPUS_VERSION,
        "spec_hash": _spec_hash(name, spec, seed), "spec": asdict(spec), "fps": src.fps,
        "format": src.version, "episodes": spec.episodes, "frames": frames, "tasks": len(tasks),
        "task_names": [t.instruction for t in tasks],
    }
    stats["seconds"] = round(time.time() - start, 2)
    stats["bytes"] = _dir_bytes(tmp)
    marker = tmp / SOURCE_MARKER
    marker.write_text(json.dumps(stats, indent=2) + "\n")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return stats


@contextlib.contextmanager
def _one_cpu(slot: int | None):
    """Run on one CPU (of those allowed; None = leave the affinity alone), restoring the affinity afterwards.

    Parallel workers each get their own core, so llvmpipe's and libx264's thread pools (sized from the CPUs a
    process may use) do not fight over the same cores.
    """
    getter = getattr(os, "sched_getaffinity", None)
    if getter is None or slot is None:  # not Linux, or in-process: nothing to pin
        yield
        return
    allowed = sorted(getter(0))
    os.sched_setaffinity(0, {allowed[slot % len(allowed)]})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


def _build_group(names: Sequence[str], root: str, seed: int, scale: str, progress: bool,
                 slot: int | None) -> list[dict]:
    """Worker entry point (top level so it pickles under spawn): build `names` one after another, on CPU `slot`."""
    logging.getLogger("robosuite").setLevel(logging.ERROR)
    with _one_cpu(slot):
        return [_build_source(n, root, seed, scale, progress, slot or 0) for n in names]


# ---------------------------------------------------------------------------------------------------------------
# Corpus
# ---------------------------------------------------------------------------------------------------------------


def select_gl_backend() -> str:
    """The offscreen GL backend the workers use: $MUJOCO_GL if set, else the first of EGL, OSMesa that can create
    a MuJoCo renderer here (probed in a subprocess, since MuJoCo fixes the backend at import). Sets MUJOCO_GL and
    PYOPENGL_PLATFORM in this process's environment (inherited by workers)."""
    if os.environ.get("MUJOCO_GL"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
        return os.environ["MUJOCO_GL"]
    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render();"
             " r.close()")
    errors = {}
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        try:
            res = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.SubprocessError) as e:
            errors[backend] = str(e)
            continue
        if res.returncode == 0:
            os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
        errors[backend] = res.stderr.strip().splitlines()[-1:] or res.returncode
    raise RuntimeError(f"no offscreen OpenGL backend works for MuJoCo here (tried: {errors}); install EGL or OSMesa "
                       "(Debian: apt-get install -y libegl1 libosmesa6) or set MUJOCO_GL")


def load_manifest(root: str | os.PathLike) -> dict | None:
    """`root/corpus.json` as a dict, or None if it is missing or unreadable."""
    path = Path(root) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _source_ok(root: Path, name: str, spec: SourceSpec, seed: int) -> bool:
    """The source folder is complete (marker present, matching this spec and seed, dataset readable)."""
    try:
        marker = json.loads((root / name / SOURCE_MARKER).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return (marker.get("spec_hash") == _spec_hash(name, spec, seed) and (root / name / "meta" / "info.json").is_file()
            and (name != "human" or (root / name / "hands" / "info.json").is_file()))


def manifest_mismatch(manifest: dict | None, seed: int, scale: str) -> str | None:
    """What makes an existing corpus manifest another corpus than (``seed``, ``scale``, this code version), as a
    phrase for the log; None when there is no manifest or it matches."""
    if not manifest:
        return None
    wanted = {"scale": scale, "seed": seed, "corpus_version": CORPUS_VERSION}
    diff = [f"{k} {manifest.get(k)!r} (wanted {v!r})" for k, v in wanted.items() if manifest.get(k) != v]
    return ", ".join(diff) or None


def _manifest_ok(manifest: dict | None, seed: int, scale: str) -> bool:
    return bool(manifest) and manifest_mismatch(manifest, seed, scale) is None \
        and set(manifest.get("sources", {})) == set(SOURCES)


#: Relative rendering cost per frame (cameras x scene weight), measured on llvmpipe at 128 px.
_COST = {"inspire": 1.0, "robotiq": 2.6, "gr1": 1.6, "human": 1.2}


def _schedule(names: Sequence[str], specs: Mapping[str, SourceSpec], workers: int) -> list[list[str]]:
    """Split sources into <= `workers` groups of similar total cost (longest first, to the lightest group)."""
    cost = {n: _COST[n] * specs[n].episodes * sum(specs[n].frames) for n in names}
    groups: list[list[str]] = [[] for _ in range(min(workers, len(names)))]
    load = [0.0] * len(groups)
    for n in sorted(names, key=lambda n: -cost[n]):
        i = int(np.argmin(load))
        groups[i].append(n)
        load[i] += cost[n]
    return [g for g in groups if g]


def _check_scale(scale: str) -> dict[str, SourceSpec]:
    if scale not in SCALES:
        raise ValueError(f"unknown mini corpus scale {scale!r}; choose one of {sorted(SCALES)}")
    return SCALES[scale]


@contextlib.contextmanager
def _locked(root: Path):
    """Hold an exclusive lock on `root/.lock` (several processes, e.g. DDP ranks, may ask for one corpus)."""
    import fcntl

    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build_corpus(root: str | os.PathLike, *, seed: int = 0, scale: str = "default", workers: int = 2,
                 progress: bool = True, sources: Sequence[str] | None = None, force: bool = False) -> dict:
    """Build the corpus's sources (those missing or stale, or all with `force`) and write the manifest.

    Args:
        root: corpus folder (created).
        seed: corpus seed: same seed -> identical arrays and frames.
        scale: "default" or "tiny" (`SCALES`).
        workers: processes that render in parallel, each on its own CPU, sources split between them by cost
            (0, or a single source to build: in this process).
        progress: tqdm bars per source.
        sources: restrict to these sources (default all).
        force: rebuild even complete sources.

    Returns:
        the manifest dict (also written to `root/corpus.json`): seed, scale, corpus_version, and per source its
        figures (episodes, frames, tasks, bytes, seconds, fps, format, spec).
    """
    specs = _check_scale(scale)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    names = list(SOURCES if sources is None else sources)
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        raise KeyError(f"unknown mini corpus sources {unknown}; sources: {list(SOURCES)}")
    root = Path(root)
    start = time.time()
    with _locked(root):
        (root / MANIFEST).unlink(missing_ok=True)  # from here on the corpus is incomplete until rewritten
        for stale in root.glob(".building-*"):  # left by a crashed build (we hold the lock: nobody is writing)
            shutil.rmtree(stale, ignore_errors=True)
        todo = [n for n in names if force or not _source_ok(root, n, specs[n], seed)]
        results: dict[str, dict] = {}
        if todo:
            select_gl_backend()
            groups = _schedule(todo, specs, max(1, int(workers)))
            if workers and workers > 0 and len(groups) > 1:
                import multiprocessing as mp
                from concurrent.futures import ProcessPoolExecutor

                # Fresh interpreters (spawn): MuJoCo/GL state is never forked. One group of sources per worker,
                # each worker on its own CPU.
                with ProcessPoolExecutor(len(groups), mp_context=mp.get_context("spawn")) as pool:
                    futures = [pool.submit(_build_group, g, str(root), seed, scale, progress, slot)
                               for slot, g in enumerate(groups)]
                    for fut in futures:
                        for stats in fut.result():
                            results[stats["source"]] = stats
            else:
                for stats in _build_group(todo, str(root), seed, scale, progress, None):
                    results[stats["source"]] = stats
        for n in SOURCES:
            if n not in results and _source_ok(root, n, specs[n], seed):
                results[n] = json.loads((root / n / SOURCE_MARKER).read_text())
        manifest = {
            "corpus_version": CORPUS_VERSION, "seed": seed, "scale": scale,
            "built_sources": todo, "seconds": round(time.time() - start, 2),
            "sources": {n: {**results[n], "path": n} for n in SOURCES if n in results},
        }
        if set(manifest["sources"]) == set(SOURCES):
            try:
                contact_sheet(root, root / "contact_sheet.png")
            except Exception as e:  # a picture must never cost the corpus; say so loudly
                log.warning("contact sheet failed: %s: %s", type(e).__name__, e)
            tmp = root / f".{MANIFEST}.tmp-{os.getpid()}"
            tmp.write_text(json.dumps(manifest, indent=2) + "\n")
            os.replace(tmp, root / MANIFEST)  # last: its presence marks a complete corpus
    return manifest


def ensure_corpus(root: str | os.PathLike, *, seed: int = 0, scale: str = "default", progress: bool = True,
                  workers: int = 2) -> dict[str, Path]:
    """Make whatever of the corpus is missing and return {source: dataset root}.

    A corpus with a manifest for this seed, scale and code version whose sources are all complete is reused as it
    is; anything else (no manifest, another seed/scale/version, a source missing or half-written) is completed by
    `build_corpus`, which rebuilds exactly the sources that are not complete.
    """
    specs = _check_scale(scale)
    root = Path(root)
    manifest = load_manifest(root)
    if not (_manifest_ok(manifest, seed, scale) and all(_source_ok(root, n, specs[n], seed) for n in SOURCES)):
        other = manifest_mismatch(manifest, seed, scale)
        if other:  # a whole other corpus is about to be replaced: minutes of rendering, so say it loudly
            log.warning("mini corpus at %s was built with %s: REPLACING it (minutes of rendering). To use it as it "
                        "is, run with data.mini_scale=%s data.mini_seed=%s", root, other, manifest.get("scale"),
                        manifest.get("seed"))
        log.info("mini corpus at %s is missing or incomplete: building (seed=%s, scale=%s)", root, seed, scale)
        manifest = build_corpus(root, seed=seed, scale=scale, workers=workers, progress=progress)
        if set(manifest["sources"]) != set(SOURCES):
            raise RuntimeError(f"mini corpus at {root}: sources {sorted(set(SOURCES) - set(manifest['sources']))} "
                               "were not built")
    return {n: root / n for n in SOURCES}


# ---------------------------------------------------------------------------------------------------------------
# Contact sheet and the Hydra task
# ---------------------------------------------------------------------------------------------------------------


def contact_sheet(root: str | os.PathLike, out: str | os.PathLike, *, episodes: int = 2, frames: int = 3,
                  scale: int = 2) -> Path:
    """A labelled PNG of `frames` frames (first, middle, last) of the first `episodes` episodes of every camera
    of every source: one row per (source, camera, episode)."""
    from PIL import Image, ImageDraw

    from gala_exp.data.lerobot import open_dataset

    rows = []
    for name in SOURCES:
        ds = open_dataset(Path(root) / name)
        for key in ds.all_video_keys:
            for ep in ds.episodes[:episodes]:
                idx = np.unique(np.linspace(0, ep.length - 1, frames).round().astype(int))
                imgs = ds.get_video_frames(ep.episode_index, idx, key)
                label = f"{name} | {key.split('.')[-1]} | ep {ep.episode_index}: {ep.tasks[0] if ep.tasks else ''}"
                rows.append((label, np.concatenate(list(imgs), axis=1)))
        ds.close()
    width = max(r.shape[1] for _, r in rows) * scale
    band = 14
    sheet = Image.new("RGB", (width, sum(r.shape[0] * scale + band for _, r in rows)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    y = 0
    for label, img in rows:
        draw.text((3, y + 1), label, fill=(0, 0, 0))
        pic = Image.fromarray(img).resize((img.shape[1] * scale, img.shape[0] * scale), Image.NEAREST)
        sheet.paste(pic, (0, y + band))
        y += img.shape[0] * scale + band
    out = Path(out)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}.png")
    sheet.save(tmp)
    os.replace(tmp, out)
    return out


def make_mini_task(cfg=None, *, root: str, seed: int = 0, scale: str = "default", workers: int = 2,
                   force: bool = False, progress: bool = True) -> dict:
    """The `make_mini` task (`python run.py experiment=make_mini`): build (or reuse) the corpus, return its figures.

    Returns metrics: per source `<name>/{episodes, frames, tasks, MB, seconds, built}` — `seconds` is the source's
    recorded build time, `built` 1 if this run (re)built it — and `total/...` sums, plus `total/wall_seconds` of this
    run. `cfg` (the composed config, passed by `train.main`) is not needed.
    """
    t0 = time.time()
    specs = _check_scale(scale)
    root = Path(root)
    complete = _manifest_ok(load_manifest(root), seed, scale) and all(_source_ok(root, n, specs[n], seed)
                                                                       for n in SOURCES)
    if force or not complete:
        manifest = build_corpus(root, seed=seed, scale=scale, workers=workers, progress=progress, force=force)
        built = set(manifest.get("built_sources", []))
    else:
        manifest, built = load_manifest(root), set()
    metrics: dict[str, Any] = {}
    for name in SOURCES:
        s = manifest["sources"][name]
        metrics[f"{name}/episodes"] = s["episodes"]
        metrics[f"{name}/frames"] = s["frames"]
        metrics[f"{name}/tasks"] = s["tasks"]
        metrics[f"{name}/MB"] = round(_dir_bytes(root / name) / 2**20, 2)
        metrics[f"{name}/seconds"] = s["seconds"]
        metrics[f"{name}/built"] = int(name in built)
    for k in ("episodes", "frames", "tasks", "MB", "seconds", "built"):
        metrics[f"total/{k}"] = round(sum(metrics[f"{n}/{k}"] for n in SOURCES), 2)
    metrics["total/MB"] = round(_dir_bytes(root) / 2**20, 2)  # with the manifest and the contact sheet
    metrics["total/wall_seconds"] = round(time.time() - t0, 2)
    return metrics
