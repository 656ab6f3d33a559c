"""The `gr1` source: GR1 arms with Fourier hands, GR00T-style LeRobot v2.0 (44-d float64, modality.json), 20 fps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gala_exp.batch import SIDES
from gala_exp.synth.mini import motions
from gala_exp.synth.mini.motions import Task
from gala_exp.synth.mini.sources.base import Source, bodies_under, closure_keys, idle_keys, in_view, next_state
from gala_exp.contracts.gr1 import STATE_44_GROUPS

__all__ = ["GR1", "gr00t_features", "gr00t_modality"]

#: GR00T's annotation columns of RoboCasa-GR1 data (int64 indices into tasks.jsonl), without the "annotation." prefix
ANNOTATIONS = ("human.action.task_description", "human.validity")


def gr00t_features(video: dict, annotations: Sequence[str] = ANNOTATIONS) -> dict[str, dict]:
    """The LeRobot v2.0 features of a RoboCasa-GR1 dataset (tests/artifacts/reference/gr1_tabletop_v2.0_meta): the ego
    view (``video``: its feature dict), 44-d float64 state and action, GR00T's ``annotation.*`` columns, reward,
    done."""
    names = [f"motor_{i}" for i in range(44)]
    scalar = {"shape": [1]}
    if list(annotations[:2]) != list(ANNOTATIONS):
        raise ValueError(f"annotations must start with {list(ANNOTATIONS)} (the reference's), got {list(annotations)}")
    extra = {f"annotation.{a}": {"dtype": "int64", **scalar} for a in annotations[2:]}
    return {  # the reference info.json's order (the parquet columns follow it)
        "observation.images.ego_view": dict(video),
        "observation.state": {"dtype": "float64", "shape": [44], "names": names},
        "action": {"dtype": "float64", "shape": [44], "names": list(names)},
        "timestamp": {"dtype": "float64", **scalar},
        "annotation.human.action.task_description": {"dtype": "int64", **scalar},
        "task_index": {"dtype": "int64", **scalar},
        "annotation.human.validity": {"dtype": "int64", **scalar},
        **extra,
        "episode_index": {"dtype": "int64", **scalar},
        "index": {"dtype": "int64", **scalar},
        "next.reward": {"dtype": "float64", **scalar},
        "next.done": {"dtype": "bool", **scalar},
    }


def gr00t_modality(annotations: Sequence[str] = ANNOTATIONS) -> dict:
    """meta/modality.json of a RoboCasa-GR1 dataset: the 44-d groups for state and action, the ego view, the
    annotation columns."""
    groups = {g: {"start": a, "end": b} for g, (a, b) in STATE_44_GROUPS.items()}
    return {"state": groups, "action": {g: dict(v) for g, v in groups.items()},
            "video": {"ego_view": {"original_key": "observation.images.ego_view"}},
            "annotation": {a: {} for a in annotations}}


class GR1(Source):
    """GR1 arms + Fourier hands, bimanual; GR00T's 44-d layout (float64), v2.0 with modality.json."""

    name = "gr1"
    version = "v2.0"
    robot_type = "GR1ArmsOnly"
    fps = 20.0
    #: GR00T / RoboCasa-GR1 modality.json: slices of the 44-d state and action.
    GROUPS = STATE_44_GROUPS
    #: [shoulder pitch, roll, yaw, elbow pitch, wrist yaw, roll, pitch]: hands in front of the chest.
    NOMINAL = {"right": np.array([-0.25, -0.20, 0.10, -1.45, 0.0, 0.0, 0.0]),
               "left": np.array([-0.25, 0.20, -0.10, -1.45, 0.0, 0.0, 0.0])}
    SPAN = np.array([0.40, 0.25, 0.40, 0.45, 1.20, 0.70, 0.60])
    WAVE = {"right": np.array([-0.75, -0.45, 0.0, -1.75, 0.0, 0.0, 0.0]),
            "left": np.array([-0.75, 0.45, 0.0, -1.75, 0.0, 0.0, 0.0])}

    def setup(self) -> None:
        super().setup()
        from gala_exp import embodiments
        from gala_exp.synth.mini.scenes import GR1_CAMERAS
        from gala_exp.embodiments.fourier import ACTUATED_TO_JOINT

        self.emb = embodiments.get("gr1_fourier")
        self.cams = GR1_CAMERAS
        groups = self._ee_joint_groups(self.emb)
        m = self.scene.model
        self._act_lo, self._act_hi, self._arm_lim = {}, {}, {}
        for side in SIDES:
            self.scene.add_joints(f"{side}_fingers", groups[side])
            lim = np.array([m.joint(n).range for n in groups[side]])  # (11, 2), MuJoCo's (radian) limits
            amap = np.array(ACTUATED_TO_JOINT)
            # Each actuated value drives several joints: keep it inside every driven joint's limits.
            self._act_lo[side] = np.array([lim[amap == a, 0].max() for a in range(6)])
            self._act_hi[side] = np.array([lim[amap == a, 1].min() for a in range(6)])
            self._arm_lim[side] = np.array([m.joint(n).range for n in self.scene.joints[f"{side}_arm"]])
        self._check = {s: bodies_under(self.scene, self.scene.roots[s]) for s in SIDES}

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
        return gr00t_features(self._video_feature())

    def writer_kwargs(self) -> dict:
        return {"modality": gr00t_modality(),
                "default_features": ("timestamp", "episode_index", "index", "task_index")}

    def _active(self, task: Task) -> tuple[str, ...]:
        if task.name.endswith("_right"):
            return ("right",)
        if task.name.endswith("_left"):
            return ("left",)
        return SIDES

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
                if in_view(scene, self.cams[0], pts, 0.04) and pts[:, 2].min() > 1.0:  # table top at 0.98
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
        for side in SIDES:
            self.scene.set_joints(f"{side}_arm", self.NOMINAL[side])
        for side in SIDES:
            is_active = side in active
            arm = self._arm_keys(rng, side, task, k, is_active)
            u = closure_keys(task, times, rng) if is_active else idle_keys(k, rng)
            hand = self._act_lo[side] + motions.interpolate(times, u, n) * (self._act_hi[side] - self._act_lo[side])
            a0, a1 = self.GROUPS[f"{side}_arm"]
            h0, h1 = self.GROUPS[f"{side}_hand"]
            state[:, a0:a1] = motions.interpolate(times, arm, n)
            state[:, h0:h1] = hand
        import torch

        joints = self.emb.state_to_joints(torch.from_numpy(state))
        videos = {c: [] for c in self.cams}
        for t in range(n):
            for side in SIDES:
                a0, a1 = self.GROUPS[f"{side}_arm"]
                self.scene.set_joints(f"{side}_arm", state[t, a0:a1])
                self.scene.set_joints(f"{side}_fingers", joints[side][t].numpy())
            self._render(self.cams, videos)
        reward = np.zeros(n)
        reward[-1] = 1.0
        done = np.zeros(n, dtype=bool)
        done[-1] = True
        frames = {"observation.state": state, "action": next_state(state), "timestamp": np.arange(n) / self.fps,
                  "next.reward": reward, "next.done": done}
        return {"frames": frames, "videos": {c: np.stack(v) for c, v in videos.items()}, "task": task.instruction,
                "annotations": {"annotation.human.action.task_description": task.instruction,
                                "annotation.human.validity": "valid"}}
