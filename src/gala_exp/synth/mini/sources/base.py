"""What every mini-corpus source shares: its build budget (`SourceBudget`), the `Source` base class (scene,
features, one episode's generator) and the small pose and keyframe helpers the four sources use."""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gala_exp.synth.mini import motions
from gala_exp.synth.mini.motions import Task

__all__ = [
    "Source",
    "SourceBudget",
    "axis_rotation",
    "bodies_under",
    "closure_keys",
    "idle_keys",
    "in_view",
    "next_state",
    "quat_wxyz",
    "random_rotation",
]


@dataclass(frozen=True)
class SourceBudget:
    """How much of one source to make: episodes, frames per episode (inclusive range) and image size (H, W)."""

    episodes: int
    frames: tuple[int, int]
    image: tuple[int, int] = (128, 128)



def next_state(state: np.ndarray) -> np.ndarray:
    """Action = the next frame's state (the joint targets a position controller tracks); the last repeats."""
    return np.concatenate([state[1:], state[-1:]], axis=0)


def quat_wxyz(rot: np.ndarray) -> np.ndarray:
    """(3, 3) rotation -> (4,) quaternion (w, x, y, z), scipy's: its sign is not canonical (w may be < 0).

    Not `geometry.rotations.matrix_to_quaternion` (w >= 0): the human source stores these quaternions
    (meta/procedural_hand_pose.npz), so their sign is part of the corpus's content under CORPUS_VERSION.
    """
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(rot).as_quat()
    return np.array([w, x, y, z])


def random_rotation(rng: np.random.Generator, max_deg: float) -> np.ndarray:
    """A rotation about a uniformly random axis by an angle uniform in [0, max_deg] degrees."""
    from scipy.spatial.transform import Rotation

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(axis * np.radians(rng.uniform(0.0, max_deg))).as_matrix()


def axis_rotation(axis: str, deg: float) -> np.ndarray:
    """(3, 3) rotation about the coordinate axis "x" | "y" | "z" by `deg` degrees."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_euler(axis, deg, degrees=True).as_matrix()


def in_view(scene, key: str, points: np.ndarray, margin: float = 0.06) -> bool:
    """All `points` (N, 3) project inside camera `key`'s image, `margin` (fraction) away from the borders."""
    uv, depth = scene.project(key, points)
    h, w = scene.height, scene.width
    return bool(np.all(depth > 0.05) and np.all(uv[:, 0] > margin * w) and np.all(uv[:, 0] < (1 - margin) * w)
                and np.all(uv[:, 1] > margin * h) and np.all(uv[:, 1] < (1 - margin) * h))


def closure_keys(task: Task, times: np.ndarray, rng: np.random.Generator, jitter: float = 0.08) -> np.ndarray:
    """(K, 6) closure keyframes of `task`'s program."""
    if len(times) != len(task.program):
        raise ValueError(f"task {task.name!r}: {len(task.program)} program steps for {len(times)} keyframes")
    return np.stack([motions.posture(p, rng, jitter) for p in task.program])


def idle_keys(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 6) closure keyframes of a relaxed, idle hand: mostly open, drifting."""
    return np.clip(rng.uniform(0.0, 0.35, size=(n, 6)), 0.0, 1.0)


def bodies_under(scene, root_body: str) -> np.ndarray:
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


class Source(abc.ABC):
    """One source: its scene, features and the generator of one episode (one subclass per module of `sources/`)."""

    name: str = ""
    version: str = "v3.0"  # the LeRobot codebase_version it is written in
    robot_type: str | None = None
    fps: float  # frames per second of the recorded episodes

    def __init__(self, spec: SourceBudget):
        self.spec = spec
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
        from gala_exp.synth.mini.scenes import SCENE_BUILDERS

        self.scene = SCENE_BUILDERS[self.name](self.spec.image)

    def close(self) -> None:
        if self.scene is not None:
            self.scene.close()
            self.scene = None

    def writer_kwargs(self) -> dict:
        """Extra `LeRobotWriter` arguments (GR00T's modality.json, default columns)."""
        return {}

    def sidecar_writer(self, root: Path):
        """The writer of the source's per-frame sidecar beside the dataset at `root`, or None (only the human
        source has one: its hand meshes, written with `episode()`'s "hands")."""
        return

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
