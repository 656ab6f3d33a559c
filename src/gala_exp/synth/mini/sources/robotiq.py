"""The `robotiq` source: a Panda arm with a Robotiq 2F-85 gripper (DROID-like), LeRobot v3.0, 15 fps."""

from __future__ import annotations

import numpy as np

from gala_exp.synth.mini import motions
from gala_exp.synth.mini.motions import Task
from gala_exp.synth.mini.sources.base import Source, bodies_under, closure_keys, in_view, next_state

__all__ = ["Robotiq"]


class Robotiq(Source):
    """Panda + Robotiq 2F-85 (DROID-like); state = 7 arm joints + gripper position in [0, 1]."""

    name = "robotiq"
    robot_type = "panda_robotiq_2f85"
    fps = 15.0
    HOME = np.array([0.0, np.pi / 16, 0.0, -np.pi / 2 - np.pi / 3, 0.0, np.pi - 0.2, np.pi / 4])  # robosuite's
    SPAN = np.array([0.55, 0.30, 0.45, 0.40, 0.90, 0.45, 1.40])  # keyframe offsets: a visible workspace
    NAMES = [f"joint_{i}" for i in range(7)] + ["gripper_position"]

    def setup(self) -> None:
        super().setup()
        from gala_exp import embodiments
        from gala_exp.synth.mini.scenes import ROBOTIQ_CAMERAS

        self.emb = embodiments.get("robotiq_2f85")
        self.cams = ROBOTIQ_CAMERAS
        self._fingers = self._ee_joint_groups(self.emb)["right"]
        self.scene.add_joints("gripper", self._fingers)
        lim = np.array([self.scene.model.joint(n).range for n in self.scene.joints["arm"]])
        self._arm_lo, self._arm_hi = lim[:, 0], lim[:, 1]
        self._check_bodies = bodies_under(self.scene, self.scene.roots["right"])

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
            if in_view(scene, key, pts, 0.08) and pts[:, 2].min() > 0.84:  # above the table top (0.80)
                return q
        return self.HOME.copy()

    def episode(self, rng, task, n):
        k = len(task.program)
        times = motions.keyframe_times(rng, n, k)
        g_keys = closure_keys(task, times, rng)[:, :4].mean(axis=1, keepdims=True)  # mean finger closure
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
        return {"frames": {"observation.state": state, "action": next_state(state)},
                "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction}
