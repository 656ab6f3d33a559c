"""Registers the 24 `gr1_unified/*` ids of RoboCasa GR-1 tabletop as fake envs emitting RoboCasa's keys (tests)."""

import gymnasium as gym
from fake_envs import FakeGR1Env

from gala_exp.eval.robocasa import ROBOCASA_TASKS


class GrootRoboCasaEnv(FakeGR1Env):
    def __init__(self, enable_render: bool = True, **kw) -> None:
        super().__init__(**{"success_step": "seeded", "robocasa_keys": True, **kw})


for _task, _group, _rate in ROBOCASA_TASKS:
    if _task not in gym.envs.registry:
        gym.register(_task, entry_point=GrootRoboCasaEnv, disable_env_checker=True)
