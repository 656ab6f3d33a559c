"""One closed-loop episode — the rollout step every GR-1 runner shares — and the episode-seed rule
(docs/design.md §5). numpy and the stdlib only: the in-process evaluator, the RoboCasa client, the scripted experts'
check and the demonstrations writer all run episodes through :func:`run_episode`.

::

    obs = env.reset(seed=episode_seed(seed, task, episode)); policy.reset(seed=...)
    repeat until success, termination or max_steps (720) env steps:
        chunk = policy.get_action(obs)                      {"action.<part>": (ACTION_HORIZON = 16, d)}
        execute actions 0..action_steps-1 of it whole       (ACTION_STEPS = 16: a reading, see below)
        success |= info["success"] at every executed step   (OR-accumulated per env step in the chunk)

*Readings* (App. C is silent): success is OR-accumulated over every executed env step, and the episode ends at the
end of the chunk in which it first appeared (GR00T's MultiStepWrapper does the same); a chunk is cut short only by
the env terminating or truncating, or by ``max_steps``. Each episode's seed depends only on (seed, task, episode),
so serial and parallel runs of a deterministic policy give the same records.
"""

from __future__ import annotations

import os
import sys
import time
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gala_exp.contracts.gr00t import LANGUAGE_KEY

__all__ = ["ACTION_STEPS", "MAX_STEPS", "EpisodeResult", "describe_policy", "die_with_parent", "episode_seed",
           "one_thread_per_worker", "run_episode"]

MAX_STEPS = 720  # App. C: "Each episode is limited to 720 simulation steps"
#: *reading*: App. C gives no chunk length. 16 = GR00T N1.5's simulation service (n_action_steps, the whole chunk);
#: GR00T N1.6's README runs 8 (``evaluator.action_steps=8``, ``--action-steps 8``); the records say which ran
ACTION_STEPS = 16


@dataclass
class EpisodeResult:
    """One episode: ``success`` (OR-accumulated), ``steps`` executed, ``success_step`` (1-based env step at which
    success first showed, or None), ``error`` (the exception that ended it, or None)."""

    task: str
    episode: int
    seed: int
    success: bool
    steps: int = 0
    chunks: int = 0
    success_step: int | None = None
    instruction: str = ""
    error: str | None = None
    seconds: float = 0.0
    video: str | None = None
    milestones: dict | None = None  # an env's ``episode_milestones()`` (how far it got), where it has one


def episode_seed(seed: int, task: str, episode: int) -> int:
    """The env seed of one episode: depends only on (seed, task name, episode index), not on order or worker."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(task.encode()), int(episode)]).generate_state(1)[0])


def _instruction(obs: Mapping[str, Any], key: str) -> str:
    v = obs.get(key, "")
    if isinstance(v, (list, tuple, np.ndarray)):
        v = np.asarray(v).ravel()
        v = v[0] if v.size else ""
    return str(v)


def run_episode(env, policy, *, task: str, episode: int, seed: int, max_steps: int = MAX_STEPS,
                action_steps: int = ACTION_STEPS, video_key: str | None = None,
                language_key: str = LANGUAGE_KEY) -> tuple[EpisodeResult, list[np.ndarray]]:
    """One closed-loop episode (module docstring). Returns the record and, when ``video_key`` is given, the
    frames seen (the reset frame, then one per env step). Exceptions propagate (the caller records them).

    A policy with a ``bind_env(env)`` method (the scripted experts, which read privileged simulator state) is
    bound to the episode's env before the reset."""
    start = time.time()
    s = episode_seed(seed, task, episode)
    bind = getattr(policy, "bind_env", None)
    if bind is not None:  # an in-process policy that reads privileged state (the scripted experts)
        bind(env)
    obs, _info = env.reset(seed=s)
    reset = getattr(policy, "reset", None)
    if reset is not None:
        try:
            reset(seed=s)
        except TypeError:  # a policy whose reset takes no seed
            reset()
    rec = EpisodeResult(task, episode, s, False, instruction=_instruction(obs, language_key))
    frames = [np.asarray(obs[video_key])] if video_key and video_key in obs else []
    # an env that can skip rendering (the embedded suite) renders only where the policy looks, unless recording
    skip = getattr(getattr(env, "unwrapped", env), "skip_next_frame", None)
    lazy_frames = callable(skip) and not frames
    done = False
    while rec.steps < max_steps and not done and not rec.success:
        chunk = policy.get_action(obs)
        if not chunk:
            raise ValueError("the policy returned no action")
        for k, v in chunk.items():
            if np.ndim(v) < 2 or len(v) < action_steps:
                raise ValueError(f"{k}: an action chunk needs >= {action_steps} steps (action_steps), got shape "
                                 f"{np.shape(v)}")
        rec.chunks += 1
        for i in range(action_steps):
            if rec.steps >= max_steps:
                break
            if lazy_frames and i < action_steps - 1:
                skip()  # no frame for a step the policy does not look at (the chunk's last one it does)
            obs, _reward, terminated, truncated, info = env.step({k: np.asarray(v[i]) for k, v in chunk.items()})
            rec.steps += 1
            if frames:
                frames.append(np.asarray(obs[video_key]))
            if bool(np.any(info.get("success", False))) and not rec.success:
                rec.success, rec.success_step = True, rec.steps
            if terminated or truncated:
                done = True
                break
    milestones = getattr(getattr(env, "unwrapped", env), "episode_milestones", None)
    if callable(milestones):
        rec.milestones = dict(milestones())
    rec.seconds = time.time() - start
    return rec, frames


def die_with_parent() -> None:
    """Linux: this worker process gets SIGTERM when its parent dies (a killed evaluation or demo run must not
    leave workers rendering and writing on their own). Elsewhere a no-op."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # 1 = PR_SET_PDEATHSIG
        except OSError:  # no libc by that name: keep the default
            pass


def one_thread_per_worker() -> None:
    """An episode worker computes on one core: ``OMP_NUM_THREADS=1`` for what it imports later, and torch's
    intra-op pool at one thread if torch is already imported. The environment variable alone comes too late in a
    spawned worker: unpickling its initializer's arguments (a policy factory) imports torch, whose pool then has
    one thread per core, and N workers run N x cores threads that spin against each other and against MuJoCo (a
    720-step episode took 16-28 s with 2 workers on 2 cores, 7-10 s with this; bench/sim.py)."""
    os.environ["OMP_NUM_THREADS"] = "1"
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def describe_policy(policy: Any) -> dict[str, Any]:
    """What a policy (or a factory of one) is, for the records: its ``describe()`` when it has one (a served
    policy: the address, the envelope and what the server says it serves), else its class or factory."""
    describe = getattr(policy, "describe", None)
    if callable(describe):
        return dict(describe())
    func = getattr(policy, "func", None)  # functools.partial: a factory
    if func is not None:
        return {"factory": f"{func.__module__}.{func.__qualname__}",
                **{k: (v if isinstance(v, (int, float, str, bool, type(None))) else repr(v))
                   for k, v in getattr(policy, "keywords", {}).items()}}
    return {"class": f"{type(policy).__module__}.{type(policy).__qualname__}"}
