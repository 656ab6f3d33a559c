"""Fake gymnasium envs with known success timing, in the RoboCasa GR-1 observation layout (numpy + gymnasium only:
the fake `robocasa` package of the light-client test imports this module too).

``FakeGR1Env(success_step=k)``: ``info["success"]`` is True at env step k only (1-based; a momentary success, so
only OR-accumulation sees it); ``success_step="seeded"`` derives k from the reset seed (some seeds never
succeed), so episodes differ and serial/parallel runs can be compared. ``raise_on_step`` / ``raise_on_reset``
make it fail. ``gate``: success also at any step whose ``action.waist[0]`` exceeds it (the outcome then follows the
policy's random draws). ``robocasa_keys``: the ego view under RoboCasa's key (``video.ego_view_bg_crop_pad_res256_freq20``,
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
                 robocasa_keys: bool = False, gate: float | None = None) -> None:
        self.task, self.success_step, self.raise_on_step = task, success_step, raise_on_step
        self.gate = gate
        self.raise_on_reset, self.terminate_on_success = raise_on_reset, terminate_on_success
        self.frame, self.robocasa_keys = frame, robocasa_keys
        self.t, self.k, self.actions = 0, None, []
        self.observation_space = gym.spaces.Dict({})
        self.action_space = gym.spaces.Dict({f"action.{p}": gym.spaces.Box(-5, 5, (d,)) for p, d in PARTS.items()})

    def _obs(self):
        img = np.full((self.frame, self.frame, 3), (self.t * 3) % 256, np.uint8)
        obs = {f"state.{p}": np.full(d, 0.01 * self.t, np.float32) for p, d in PARTS.items()}  # RoboCasa's float32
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
        if self.gate is not None:  # the outcome follows the policy's draws: success once waist[0] passes the gate
            success = success or float(np.asarray(action["action.waist"])[0]) > self.gate
        return self._obs(), 0.0, bool(success and self.terminate_on_success), False, {"success": success}


class FakeEnvFactory:
    """Picklable ``task -> FakeGR1Env``: ``default`` kwargs, overridden per task by ``per_task[task]``."""

    def __init__(self, per_task: dict | None = None, **default) -> None:
        self.per_task, self.default = dict(per_task or {}), default

    def __call__(self, task: str) -> FakeGR1Env:
        return FakeGR1Env(task, **{**self.default, **self.per_task.get(task, {})})


class FakeSimEnv(gym.Env):
    """A fake of the embedded suite's replayable env: 29 joints that move halfway to their targets each step, a
    seeded privileged ``goal`` for ``left_arm[0]`` (success within 0.01 of it: ``terminated``), the
    ``get_sim_state`` / ``set_sim_state`` / ``render_ego`` trio the demonstration writer replays, and an ego view
    that is a deterministic picture of the state (so a replayed frame can be checked against the live one)."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "fake", render: bool = True, image_size: int = 16, max_steps: int = 720) -> None:
        self.task, self.render_on, self.image_size, self.max_steps = task, render, image_size, max_steps
        self.q, self.goal, self.t = np.zeros(29), 0.0, 0
        self.observation_space = gym.spaces.Dict({})
        self.action_space = gym.spaces.Dict({f"action.{p}": gym.spaces.Box(-5, 5, (d,)) for p, d in PARTS.items()})

    def _parts(self, vec):
        out, i = {}, 0
        for p, d in PARTS.items():
            out[p] = vec[i:i + d]
            i += d
        return out

    def render_ego(self) -> np.ndarray:
        img = np.zeros((self.image_size, self.image_size, 3), np.uint8)
        img[..., 0] = int(np.clip(self.q[0] * 200, 0, 255))
        img[..., 1] = int(self.goal * 255)
        img[: self.image_size // 2, :, 2] = (self.t * 7) % 256
        return img

    def _obs(self):
        obs = {f"state.{p}": v.copy() for p, v in self._parts(self.q).items()}
        obs["annotation.human.coarse_action"] = f"move the left shoulder for {self.task}"
        if self.render_on:
            obs["video.ego_view"] = self.render_ego()
        return obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.q, self.t = np.zeros(29), 0
        self.goal = float(self.np_random.uniform(0.3, 1.0))
        return self._obs(), {}

    def step(self, action):
        target = np.concatenate([np.asarray(action[f"action.{p}"], np.float64).reshape(d) for p, d in PARTS.items()])
        self.q = self.q + 0.5 * (target - self.q)
        self.t += 1
        success = abs(self.q[0] - self.goal) < 0.01
        return self._obs(), float(success), success, (not success) and self.t >= self.max_steps, {"success": success}

    def get_sim_state(self) -> np.ndarray:
        return np.concatenate([self.q, [self.goal, self.t]])

    def environment_state(self) -> np.ndarray:
        """The privileged 6 values the demonstration writer records: here the goal, then zeros."""
        return np.array([self.goal, 0.0, 0.0, 0.0, 0.0, 0.0])

    def set_sim_state(self, state) -> None:
        state = np.asarray(state, np.float64)
        self.q, self.goal, self.t = state[:29].copy(), float(state[29]), int(state[30])


class FakeSimEnvFactory:
    """Picklable ``task -> FakeSimEnv``."""

    def __init__(self, **kw) -> None:
        self.kw = kw

    def __call__(self, task: str) -> FakeSimEnv:
        return FakeSimEnv(task, **self.kw)


class FakeExpert:
    """A privileged 'expert' of :class:`FakeSimEnv`: commands ``left_arm[0]`` to the env's goal, but never beyond
    ``reach`` (goals above it fail: a known success rate, (reach - 0.3) / 0.7)."""

    def __init__(self, reach: float = 0.85) -> None:
        self.reach, self.env, self.calls = reach, None, 0

    def bind_env(self, env) -> None:
        self.env = env

    def reset(self, seed=None) -> None:
        pass

    def get_modality_config(self):
        return {}

    def get_action(self, obs):
        self.calls += 1
        chunk = {f"action.{p}": np.zeros((16, d)) for p, d in PARTS.items()}
        chunk["action.left_arm"][:, 0] = min(self.env.goal, self.reach)
        return chunk
