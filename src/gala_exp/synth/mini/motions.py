"""Smooth keyframe motions for the mini corpus: minimum-jerk interpolation, hand postures and task programs.

Every trajectory in the corpus is a sequence of keyframes joined by minimum-jerk segments,
``s(τ) = 10τ³ - 15τ⁴ + 6τ⁵``: position, velocity and acceleration are continuous and velocity and acceleration
vanish at each keyframe, the profile of human reaching (Flash & Hogan 1985) and of most teleoperated robot motion.
Rotations follow the same profile along the geodesic (slerp).

Hand postures live in a normalised *closure* space u ∈ [0, 1]^6 shared by all hands:
``[pinky, ring, middle, index, thumb bend, thumb rotation]`` — robosuite's 6-DoF grouping for the Fourier and
Inspire hands (`gala_exp.embodiments.fourier`), 0 = open, 1 = closed. Each source maps u to its own joints
(`sources/`): the Fourier hands take the six values directly, the Inspire hand spreads them over its 12 joints,
the Robotiq gripper uses the mean finger closure, the procedural human hand blends its named poses. A task
program (`TASKS`) is a short list of (posture, duration) keyframes with a wrist-motion style; random jitter on
every keyframe, and postures that visit both ends of u in most tasks, make every joint sweep most of its range
across a corpus of a few dozen episodes (the slow test checks it).

Everything is numpy and deterministic given the `numpy.random.Generator` passed in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

__all__ = [
    "CLOSURE_DOFS",
    "POSTURES",
    "TASKS",
    "Task",
    "interpolate",
    "interpolate_rotations",
    "keyframe_times",
    "min_jerk",
    "posture",
    "tasks_for",
]

#: The closure space's axes (robosuite's 6-DoF hand grouping).
CLOSURE_DOFS: tuple[str, ...] = ("pinky", "ring", "middle", "index", "thumb_bend", "thumb_rot")

#: Named postures in closure space, [pinky, ring, middle, index, thumb bend, thumb rotation].
POSTURES: dict[str, tuple[float, ...]] = {
    "open": (0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    "fist": (1.0, 1.0, 1.0, 1.0, 1.0, 0.9),
    "grasp": (0.75, 0.75, 0.75, 0.75, 0.7, 1.0),  # power grasp around a ball/can
    "pinch": (0.3, 0.3, 0.35, 0.6, 0.65, 1.0),  # thumb to index
    "point": (1.0, 1.0, 1.0, 0.0, 0.85, 0.45),  # index extended
    "half": (0.5, 0.5, 0.5, 0.5, 0.5, 0.5),
}


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk profile 10τ³ - 15τ⁴ + 6τ⁵ on τ clipped to [0, 1] (0 -> 0, 1 -> 1, flat at both ends)."""
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    return t * t * t * (10.0 + t * (-15.0 + 6.0 * t))


def keyframe_times(rng: np.random.Generator, n_frames: int, n_keys: int, jitter: float = 0.3) -> np.ndarray:
    """(n_keys,) int64 increasing frame indices from 0 to n_frames - 1, spaced evenly +- `jitter` of a gap."""
    if n_keys < 2 or n_frames < n_keys:
        raise ValueError(f"keyframe_times: need 2 <= n_keys <= n_frames, got n_keys={n_keys}, n_frames={n_frames}")
    gaps = 1.0 + jitter * rng.uniform(-1.0, 1.0, size=n_keys - 1)
    t = np.concatenate([[0.0], np.cumsum(gaps)])
    t = np.round(t / t[-1] * (n_frames - 1)).astype(np.int64)
    for i in range(1, n_keys):  # keep them strictly increasing after rounding
        t[i] = max(t[i], t[i - 1] + 1)
    t[-1] = n_frames - 1
    if np.any(np.diff(t) <= 0):  # only possible when n_frames is barely >= n_keys
        t = np.linspace(0, n_frames - 1, n_keys).round().astype(np.int64)
    return t


def interpolate(times: np.ndarray, values: np.ndarray, n_frames: int) -> np.ndarray:
    """Piecewise minimum-jerk interpolation.

    Args:
        times: (K,) strictly increasing frame indices, times[0] = 0, times[-1] = n_frames - 1.
        values: (K, D) keyframe values.
        n_frames: T.
    Returns:
        (T, D) float64; frame times[k] equals values[k] exactly.
    """
    times = np.asarray(times, dtype=np.int64)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[0] != times.shape[0]:
        raise ValueError(f"interpolate: values must be (K, D) with K = len(times) = {len(times)}, got {values.shape}")
    if times[0] != 0 or times[-1] != n_frames - 1 or np.any(np.diff(times) <= 0):
        raise ValueError(f"interpolate: times must increase strictly from 0 to {n_frames - 1}, got {times.tolist()}")
    t = np.arange(n_frames)
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    tau = (t - times[seg]) / (times[seg + 1] - times[seg])
    s = min_jerk(tau)[:, None]
    return values[seg] * (1.0 - s) + values[seg + 1] * s


def interpolate_rotations(times: np.ndarray, rotations: np.ndarray, n_frames: int) -> np.ndarray:
    """Minimum-jerk slerp between keyframe rotations: (K, 3, 3) at `times` -> (T, 3, 3) float64."""
    times = np.asarray(times, dtype=np.int64)
    rot = Rotation.from_matrix(np.asarray(rotations, dtype=np.float64))
    t = np.arange(n_frames)
    seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    tau = min_jerk((t - times[seg]) / (times[seg + 1] - times[seg]))
    # Re-time each frame onto the uniform slerp clock: keyframe k at k, so frame t sits at seg + s(tau).
    slerp = Slerp(np.arange(len(times), dtype=np.float64), rot)
    return slerp(seg + tau).as_matrix()


def posture(name: str, rng: np.random.Generator | None = None, jitter: float = 0.0) -> np.ndarray:
    """(6,) closure vector of a named posture, with uniform jitter of +-`jitter` per DoF, clipped to [0, 1]."""
    if name not in POSTURES:
        raise KeyError(f"unknown posture {name!r}; known: {', '.join(POSTURES)}")
    u = np.asarray(POSTURES[name], dtype=np.float64)
    if rng is not None and jitter > 0:
        u = u + rng.uniform(-jitter, jitter, size=u.shape)
    return np.clip(u, 0.0, 1.0)


@dataclass(frozen=True)
class Task:
    """One task: a language instruction, a closure program and a wrist-motion style.

    Attributes:
        name: short id ("grasp", "release", ...).
        instruction: the language instruction stored in the dataset.
        program: keyframe postures, in order (names of `POSTURES`); the first and last frames are keyframes.
        wrist: wrist-motion style: "reach" (move to a target, then lift), "still" (small drift), "wave" (side to
            side rotation about the forearm), "point" (aim, then hold).
    """

    name: str
    instruction: str
    program: tuple[str, ...]
    wrist: str = "reach"


#: Task programs shared by the hand sources (instructions are phrased per source by `tasks_for`).
TASKS: dict[str, Task] = {
    "grasp": Task("grasp", "grasp the {obj}", ("open", "open", "grasp", "fist", "grasp"), "reach"),
    "release": Task("release", "release the {obj}", ("fist", "grasp", "open", "open"), "reach"),
    "pinch": Task("pinch", "pinch the {small}", ("open", "pinch", "pinch", "open", "pinch"), "reach"),
    "point": Task("point", "point at the {target}", ("open", "point", "point", "point", "open"), "point"),
    "wave": Task("wave", "wave", ("open", "open", "open", "open", "open"), "wave"),
    "open_close": Task("open_close", "open and close the hand", ("open", "fist", "open", "fist", "open"), "still"),
}


def tasks_for(source: str, names: Sequence[str], objects: dict[str, str]) -> list[Task]:
    """Source-specific copies of `TASKS[names]` with the instruction's placeholders filled from `objects`
    (keys obj, small, target), e.g. {"obj": "ball", "small": "block", "target": "green target"}."""
    out = []
    for n in names:
        t = TASKS[n]
        out.append(Task(t.name, t.instruction.format(**objects), t.program, t.wrist))
    return out
