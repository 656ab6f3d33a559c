"""Closed-loop simulation as an ``evaluator`` of ``experiment=eval`` (App. C; ``conf/evaluator/sim_mini.yaml``).

::

    python run.py experiment=eval evaluator=sim_mini policy=scripted      # the embedded suite, the scripted expert
    python run.py experiment=eval evaluator=sim_mini policy=random        # App. C's near-zero control
    python run.py experiment=eval evaluator=sim_mini evaluator.server.port=5555   # a policy served elsewhere

A simulation evaluator measures a *policy*, not a stage-1 model: the eval task builds ``cfg.policy`` (or a
:class:`~gala_exp.policies.server.PolicyClient` when ``server`` is set: GR00T's own policies, the authors' released
service and ours are then evaluated by the same code) and hands it over; :func:`gala_exp.eval.rollout.evaluate`
runs the episodes. The protocol's outputs (``episodes.jsonl``, ``per_task.{md,csv}``, ``success.png``, videos, its
own ``metrics.json``) go to ``<run dir>/<out_subdir>`` so that the task's ``metrics.json`` in the run dir (seed,
overrides, commit) is not overwritten; the task's file holds the same numbers.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from gala_exp.contracts.rollout import ACTION_STEPS, MAX_STEPS
from gala_exp.eval.rollout import evaluate

log = logging.getLogger(__name__)

__all__ = ["SimEvaluator"]


class SimEvaluator:
    """App. C's protocol over ``tasks`` with the envs ``env`` makes; called with the policy by the eval task.

    Args:
        tasks: task ids ``env`` understands; None = every task the factory lists (its ``tasks``).
        env: a picklable ``task -> gymnasium env`` factory (Hydra builds it from the config's ``env`` node).
        episodes, max_steps, action_steps, seed, workers, videos_per_task, fps: :func:`evaluate`'s.
        server: None, or ``{host, port, api_token, timeout_ms}`` of a running policy server to evaluate instead of
            ``cfg.policy``.
        out_subdir: where in the run dir the protocol writes.
        reference: optional published success per task (shown beside ours).
        name: the evaluator's name in tables and logs.
    """

    needs_policy = True  # the eval task hands a policy over, not a stage-1 model

    def __init__(self, tasks: Sequence[str] | None, env: Callable[[str], Any], *, episodes: int = 5,
                 max_steps: int = MAX_STEPS, action_steps: int = ACTION_STEPS, seed: int = 0, workers: int = 0,
                 videos_per_task: int = 1, fps: float = 20.0, server: Mapping[str, Any] | None = None,
                 out_subdir: str = "sim", reference: Mapping[str, float] | None = None, progress: bool = True,
                 name: str = "sim") -> None:
        if tasks is None:  # every task of the suite the factory builds
            tasks = getattr(env, "tasks", None)
            if tasks is None:
                raise ValueError(f"SimEvaluator: tasks=null needs an env factory that lists its tasks (a `tasks` "
                                 f"attribute); {type(env).__name__} has none: pass the task ids")
        tasks = list(tasks)
        if not tasks:
            raise ValueError("SimEvaluator: no tasks given")
        if len(set(tasks)) != len(tasks):
            raise ValueError(f"SimEvaluator: tasks repeat: {tasks}")
        if not callable(env):
            raise TypeError(f"SimEvaluator: env must be a task -> env factory, got {type(env).__name__}")
        self.tasks, self.env = tasks, env
        self.episodes, self.max_steps, self.action_steps = int(episodes), int(max_steps), int(action_steps)
        self.seed, self.workers, self.videos_per_task, self.fps = int(seed), int(workers), int(videos_per_task), fps
        self.server = dict(server) if server else None
        self.out_subdir, self.reference, self.progress, self.name = out_subdir, reference, progress, name

    def policy_from_server(self):
        """A :class:`PolicyClient` of ``server`` (None when no server is configured)."""
        if not self.server:
            return None
        from gala_exp.policies.server import DEFAULT_HOST, PolicyClient

        s = self.server
        unknown = set(s) - {"host", "port", "api_token", "timeout_ms", "gr00t_envelope"}
        if unknown:
            raise ValueError(f"SimEvaluator: unknown server keys {sorted(unknown)} (host, port, api_token, "
                             "timeout_ms, gr00t_envelope)")
        if s.get("port") is None:
            raise ValueError("SimEvaluator: server.port is required to evaluate a served policy")
        return PolicyClient(s.get("host") or DEFAULT_HOST, int(s["port"]), timeout_ms=int(s.get("timeout_ms") or 15000),
                            api_token=s.get("api_token"), gr00t_envelope=s.get("gr00t_envelope") or "n1.6")

    def __call__(self, *, policy: Any, out_dir: str | Path, identity: dict | None = None) -> dict[str, float]:
        out = Path(out_dir) / self.out_subdir
        log.info("closed-loop evaluation: %d tasks x %d episodes (max %d steps, chunks of %d) -> %s", len(self.tasks),
                 self.episodes, self.max_steps, self.action_steps, out)
        metrics = evaluate(policy, self.tasks, episodes=self.episodes, max_steps=self.max_steps,
                           action_steps=self.action_steps, seed=self.seed, env_factory=self.env, out_dir=out,
                           workers=self.workers, videos_per_task=self.videos_per_task, fps=self.fps,
                           progress=self.progress, reference=self.reference, identity=identity)
        log.info("per-task table: %s; plot: %s", out / "per_task.md", out / "success.png")
        return {k: float(v) for k, v in metrics.items()}
