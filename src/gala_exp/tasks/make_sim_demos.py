"""The `make_sim_demos` task (`python run.py experiment=make_sim_demos`): scripted demonstrations of the embedded
GR-1 suite as LeRobot v2.0 GR00T datasets, one per task (:mod:`gala_exp.synth.sim_demos`)."""

from __future__ import annotations

import time
from typing import Any

import hydra
from omegaconf import DictConfig

from gala_exp.synth.sim_demos import make_demos

__all__ = ["make_sim_demos_task"]


def make_sim_demos_task(cfg: DictConfig, *, root: str, env: Any, tasks=None, episodes_per_task: int = 8,
                        max_attempts_per_task: int | None = None, seed: int = 0, max_steps: int = 720,
                        action_steps: int = 16, image_size: int = 128, workers: int = 2,
                        progress: bool = True, noise=None, knock=None) -> dict:
    """Build (or resume) the demonstrations under ``root`` with the expert ``cfg.policy`` (``policy=scripted``).

    ``env`` is the env-factory node (``_partial_``: ``_target_`` + its settings); it is built twice, without a renderer
    for the expert's rollouts and with one at ``image_size`` for the replay. Returns per task ``<task>/{episodes,
    frames, attempts, success_rate}`` and ``total/{episodes, frames, wall_seconds}``. ``noise``: the keyword
    arguments of :class:`~gala_exp.synth.sim_demos.ActionNoise` (disturbed execution, the expert's labels), or null;
    ``knock``: those of :class:`~gala_exp.synth.sim_demos.Knock` (the object knocked over once), or null.
    """
    t0 = time.time()
    if cfg.get("policy") is None:
        raise ValueError("make_sim_demos needs the scripted expert: policy=scripted")
    if isinstance(env, (DictConfig, dict)):  # a config node (called outside Hydra's recursive instantiation)
        env = hydra.utils.instantiate(env, _partial_=True)
    env_factory = env(render=False, image_size=image_size)
    render_factory = env(render=True, image_size=image_size)
    expert = hydra.utils.instantiate(cfg.policy, _convert_="all")
    if tasks is None:
        tasks = getattr(env_factory, "tasks", None)
        if tasks is None:
            raise ValueError(f"tasks=null needs an env factory that lists its tasks; {type(env_factory).__name__} "
                             "has none: pass task.tasks=[...]")
    out = make_demos(list(tasks), root, env_factory=env_factory, render_factory=render_factory, expert=expert,
                     episodes_per_task=episodes_per_task, max_attempts_per_task=max_attempts_per_task, seed=seed,
                     max_steps=max_steps, action_steps=action_steps, image_size=image_size, workers=workers,
                     progress=progress, noise=None if noise is None else dict(noise),
                     knock=None if knock is None else dict(knock))
    metrics: dict[str, Any] = {}
    for task, f in out["tasks"].items():
        name = task.rsplit("/", 1)[-1]
        for k in ("episodes", "frames", "attempts", "success_rate", "with_regrasp", "knocked"):
            if k in f:
                metrics[f"{name}/{k}"] = f[k]
    metrics["total/episodes"] = out["total"]["episodes"]
    metrics["total/frames"] = out["total"]["frames"]
    metrics["total/wall_seconds"] = round(time.time() - t0, 2)
    return metrics
