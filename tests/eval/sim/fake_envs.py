"""Fake gymnasium envs with known success timing, in the RoboCasa GR-1 observation layout (numpy + gymnasium only:
the fake `robocasa` package of the light-client test imports this module too).

``FakeGR1Env(success_step=k)``: ``info["success"]`` is True at env step k only (1-based; a momentary success, so
only OR-accumulation sees it); ``success_step="seeded"`` derives k from the reset seed (some seeds never
succeed), so episodes differ and serial/parallel runs can be compared. ``raise_on_step`` / ``raise_on_reset``
make it fail. ``robocasa_keys``: the ego view under RoboCasa's key (``video.ego_view_bg_crop_pad_res256_freq20``,
plus the uncropped ``video.ego_view_pad_res256_freq20``) instead of ``video.ego_view``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

PARTS = {"left_arm": 7, "right_arm": 7, "left_hand": 6, "right_hand": 6, "waist": 3}
INSTRUCTION = "pick the can from the plate and place it in the bowl"


class FakeGR1Env(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, task: str = "fake", success_step=None, raise_on_step: int | None = None,
                 raise_on_reset: bool = False, terminate_on_success: bool = False, frame: int = 16,
                 robocasa_keys: bool = False) -> None:
        self.task, self.success_step, self.raise_on_step = task, success_step, raise_on_step
        self.raise_on_reset, self.terminate_on_success = raise_on_reset, terminate_on_success
        self.frame, self.robocasa_keys = frame, robocasa_keys
        self.t, self.k, self.actions = 0, None, []
        self.observation_space = gym.spaces.Dict({})
        self.action_space = gym.spaces.Dict({f"action.{p}": gym.spaces.Box(-5, 5, (d,)) for p, d in PARTS.items()})

    def _obs(self):
        img = np.full((self.frame, self.frame, 3), (self.t * 3) % 256, np.uint8)
        obs = {f"state.{p}": np.full(d, 0.01 * self.t, np.float64) for p, d in PARTS.items()}
        obs["annotation.human.coarse_action"] = INSTRUCTION
        if self.robocasa_keys:
            obs["video.ego_view_bg_crop_pad_res256_freq20"] = img
            obs["video.ego_view_pad_res256_freq20"] = img
        else:
            obs["video.ego_view"] = img
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if self.raise_on_reset:
            raise RuntimeError("fake env: reset failed")
        self.t, self.actions = 0, []
        if self.success_step == "seeded":
            k = int(self.np_random.integers(1, 120))
            self.k = k if k % 3 else None  # a third of the seeds never succeed
        else:
            self.k = self.success_step
        return self._obs(), {}

    def step(self, action):
        for p, d in PARTS.items():
            a = np.asarray(action[f"action.{p}"])
            assert a.shape == (d,), (p, a.shape)
        self.t += 1
        self.actions.append(np.asarray(action["action.left_arm"]).copy())
        if self.raise_on_step is not None and self.t >= self.raise_on_step:
            raise RuntimeError(f"fake env: physics blew up at step {self.t}")
        success = self.k is not None and self.t == self.k
        return self._obs(), 0.0, bool(success and self.terminate_on_success), False, {"success": success}


class FakeEnvFactory:
    """Picklable ``task -> FakeGR1Env``: ``default`` kwargs, overridden per task by ``per_task[task]``."""

    def __init__(self, per_task: dict | None = None, **default) -> None:
        self.per_task, self.default = dict(per_task or {}), default

    def __call__(self, task: str) -> FakeGR1Env:
        return FakeGR1Env(task, **{**self.default, **self.per_task.get(task, {})})
