"""The `inspire` source: an Inspire right hand on a free wrist, the full-pose probe embodiment (21-d), 20 fps."""

from __future__ import annotations

import numpy as np
import torch

from gala_exp.synth.mini import motions
from gala_exp.synth.mini.motions import Task
from gala_exp.synth.mini.sources.base import (
    Source,
    axis_rotation,
    bodies_under,
    closure_keys,
    in_view,
    next_state,
    quat_wxyz,
    random_rotation,
)
from gala_exp.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix

__all__ = ["Inspire"]


class Inspire(Source):
    """Inspire right hand on a free-floating wrist: the full-pose probe embodiment (21-d state)."""

    name = "inspire"
    robot_type = "inspire_right_free_wrist"
    fps = 20.0
    #: closure DoF driving each of the 12 joints (MJCF order: thumb 1, 2, middle, distal, then 2 per finger).
    JOINT_DOF = (5, 4, 4, 4, 3, 3, 2, 2, 1, 1, 0, 0)
    POS_SPAN = np.array([0.06, 0.10, 0.07])

    def setup(self) -> None:
        super().setup()
        from scipy.spatial.transform import Rotation

        from gala_exp import embodiments
        from gala_exp.synth.mini.scenes import INSPIRE_CAMERAS, INSPIRE_WORKSPACE_CENTER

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
        self._check = bodies_under(self.scene, self.scene.roots["right"])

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
        self.scene.set_free("right", p - free_rot @ self._root_pos, quat_wxyz(free_rot))

    def _wrist_keys(self, rng, task: Task, k: int) -> tuple[np.ndarray, np.ndarray]:
        pos, rots = [], []
        for i in range(k):
            for _ in range(40):
                scale = 0.4 if task.wrist == "still" else 1.0
                p = self._center + rng.uniform(-1, 1, 3) * self.POS_SPAN * scale
                if task.wrist == "wave":
                    r = axis_rotation("z", (28 + 12 * rng.uniform()) * (1 if i % 2 else -1)) @ random_rotation(rng, 15)
                elif task.wrist == "point":  # fingers towards the camera's side and down, at the target
                    r = axis_rotation("y", 35 + 20 * rng.uniform()) @ random_rotation(rng, 25)
                elif task.name in ("grasp", "release", "pinch"):  # palm turning down towards the table
                    r = axis_rotation("y", 20 + 45 * rng.uniform()) @ random_rotation(rng, 30)
                else:
                    r = random_rotation(rng, 40 * scale)
                rot = r @ self._base
                self.set_root_pose(p, rot)
                self.scene.forward()
                pts = self.scene.data.xpos[self._check]
                if in_view(self.scene, self.cams[0], pts, 0.05):
                    break
            else:
                p, rot = self._center.copy(), self._base.copy()
            pos.append(p)
            rots.append(rot)
        return np.stack(pos), np.stack(rots)

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        u = closure_keys(task, times, rng)[:, list(self.JOINT_DOF)]  # (K, 12)
        u = np.clip(u + rng.uniform(-0.08, 0.08, size=u.shape), 0.0, 1.0)  # the 12 joints are recorded
        fingers = self._lo + motions.interpolate(times, u, n) * (self._hi - self._lo)
        pos_k, rot_k = self._wrist_keys(rng, task, k)
        pos = motions.interpolate(times, pos_k, n)
        rot = motions.interpolate_rotations(times, rot_k, n)
        state = np.concatenate([pos, matrix_to_rot6d(torch.from_numpy(rot)).numpy(), fingers], axis=1)
        state = state.astype(np.float32)
        # The rotation the stored 6-d decodes to, by the training code's own Gram-Schmidt: render that one.
        rot_r = rot6d_to_matrix(torch.from_numpy(state[:, 3:9].astype(np.float64))).numpy()
        videos = {c: [] for c in self.cams}
        for t in range(n):
            self.set_root_pose(state[t, :3].astype(np.float64), rot_r[t])
            self.scene.set_joints("fingers", state[t, 9:].astype(np.float64))
            self._render(self.cams, videos)
        return {"frames": {"observation.state": state, "action": next_state(state)},
                "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction}
