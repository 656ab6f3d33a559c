"""The `human` source: two procedural human hands seen by an egocentric camera; video + task, and the hand
sidecar a reconstructor would write."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gala_exp.batch import SIDES
from gala_exp.synth.mini import motions
from gala_exp.synth.mini.motions import Task
from gala_exp.synth.mini.sources.base import (
    Source,
    axis_rotation,
    closure_keys,
    idle_keys,
    quat_wxyz,
    random_rotation,
)

__all__ = ["Human"]


class Human(Source):
    """Two procedural human hands seen by an egocentric camera; video + task, and the hand sidecar."""

    name = "human"
    robot_type = None
    fps = 20.0
    #: closure DoF of each procedural-hand joint (procedural_hand.JOINT_NAMES order); -1 = abduction (spread).
    #: thumb: cmc_flex <- bend, cmc_abd <- rotation, mcp/ip <- bend; fingers: abd, mcp_flex, pip, dip.
    JOINT_DOF = (4, 5, 4, 4) + tuple(x for d in (3, 2, 1, 0) for x in (-1, d, d, d))
    CENTER = {"right": np.array([0.32, -0.10, 0.88]), "left": np.array([0.32, 0.10, 0.88])}
    POS_SPAN = np.array([0.07, 0.06, 0.05])

    def setup(self) -> None:
        super().setup()
        from gala_exp.embodiments.procedural_hand import ProceduralHand
        from gala_exp.synth.mini.scenes import HUMAN_CAMERAS

        self.cams = HUMAN_CAMERAS
        self.hands = {s: ProceduralHand(s) for s in SIDES}
        # The sidecar stores one topology for both hands: the right hand's faces. The left hand is its mirror image,
        # so the same triangles wind the other way on it (its own faces are these reversed) — as with a MANO left
        # hand made by mirroring; area-weighted sampling and Chamfer distances do not depend on winding.
        self.faces = self.hands["right"].faces
        if not np.array_equal(self.hands["left"].faces, self.faces[:, ::-1]):
            raise RuntimeError("procedural hands: the left mesh must be the right one mirrored (faces reversed)")
        # Palm down, fingers forward (+x world): the hand frame's +y (fingers) -> world +x.
        self._base = axis_rotation("z", -90.0)

    def sidecar_writer(self, root: Path):
        from gala_exp.lerobot.hands import HandSidecarWriter

        return HandSidecarWriter(root, self.faces, topology="procedural_capsule_hand", frame="camera",
                                 source="gala_exp.embodiments.procedural_hand (synthetic reconstruction)")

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
                r = axis_rotation("z", (25 + 10 * rng.uniform()) * (1 if i % 2 else -1)) @ axis_rotation("y", -70) @ \
                    random_rotation(rng, 10)
                p = p + np.array([0.0, 0.0, 0.06])
            elif active and task.wrist == "point":
                r = axis_rotation("y", 20 + 15 * rng.uniform()) @ random_rotation(rng, 15)
            else:
                r = random_rotation(rng, 30 * scale)
            if exit_at is not None and i == exit_at:  # this hand leaves the view sideways and comes back
                p = p + np.array([0.0, 0.55 if side == "left" else -0.55, 0.0])
            pos.append(p)
            rots.append(r @ self._base)
        return np.stack(pos), np.stack(rots)

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        active = SIDES if task.name == "open_close" else (("right",) if rng.uniform() < 0.6 else ("left",))
        exit_side = rng.choice(list(SIDES)) if rng.uniform() < 0.3 else None
        scene = self.scene
        ext, key = scene.extrinsics(self.cams[0]), self.cams[0]  # fixed camera: one world -> camera transform
        kp_cam = np.zeros((n, 2, 21, 3), dtype=np.float32)
        verts_cam = np.zeros((n, 2, self.hands["left"].num_vertices, 3), dtype=np.float32)
        valid = np.zeros((n, 2), dtype=bool)
        poses, qs = np.zeros((n, 2, 7)), np.zeros((n, 2, 20))
        for h, side in enumerate(SIDES):
            is_active = side in active
            exit_at = int(rng.integers(1, k - 1)) if exit_side == side else None
            pos_k, rot_k = self._wrist_keys(rng, side, task, k, is_active, exit_at)
            u = closure_keys(task, times, rng) if is_active else idle_keys(k, rng)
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
            poses[:, h, 3:] = np.stack([quat_wxyz(r) for r in rot])
            qs[:, h] = q
        videos = {c: [] for c in self.cams}
        for t in range(n):
            for h, side in enumerate(SIDES):
                self.hands[side].set_qpos(scene.model, scene.data, qs[t, h], poses[t, h, :3], poses[t, h, 3:],
                                          name_prefix=f"{side}_")
            self._render(self.cams, videos)
        return {"frames": {}, "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction,
                "hands": (verts_cam, kp_cam, valid),
                "pose": {"joints": qs.astype(np.float32), "wrist_pose": poses.astype(np.float32)}}
