"""Scripted demonstrations of the embedded GR-1 suite, written as LeRobot v2.0 GR00T data (one dataset per task, as
RoboCasa's GR-1 tabletop data is): ``python run.py experiment=make_sim_demos``.

::

    phase 1  for each task, attempts 0, 1, ... (episode-level jobs over worker processes):
                 env (no renderer).reset(seed = episode_seed(seed, "demos/" + task, attempt)); expert.bind_env(env)
                 run the expert in chunks of 16 until success or max_steps, recording per step the observed state,
                 the action and the simulator state it was taken in
                 -> <root>/.progress/<task>/attempt_NNNN.npz (atomic; a failure is recorded too, without arrays)
             the first `episodes_per_task` successes in attempt order are kept (at most `max_attempts_per_task`)
    phase 2  for each task (task-level jobs): env with a renderer; per kept attempt, reset with its seed, set each
             saved simulator state and render the ego view -> LeRobotWriter v2.0 in <root>/.building-<task>-<pid>,
             renamed to <root>/<task> when complete, with meta/sim_demos.json (the settings) as its marker

    <root>/<task>/  meta/{info.json, episodes.jsonl, tasks.jsonl, modality.json, stats.json, sim_demos.json}
                    data/chunk-000/episode_NNNNNN.parquet   observation.state, action (T, 44) float64;
                        observation.environment_state (T, 6) float64: the can's and the receptacle's centres
                        (world frame, metres; privileged, for the state-based control only); timestamp;
                        annotation.human.action.task_description, annotation.human.validity,
                        annotation.human.coarse_action (int64 indices into tasks.jsonl); task_index; episode_index;
                        index; next.reward; next.done
                    videos/chunk-000/observation.images.ego_view/episode_NNNNNN.mp4   (image_size, 20 fps)

Layout and columns are the RoboCasa-GR1 ones of ``tests/artifacts/reference/gr1_tabletop_v2.0_meta`` (44-d state and
action split by ``modality.json``: arms 7, hands 6 actuated joints in radians, legs 6 and neck 3 (zero here: the fixed
lower body and the held head), waist 3). ``annotation.human.coarse_action`` carries GR00T's "prefix: instruction" form,
``unlocked_waist: <instruction>`` (our suite moves the waist).

Readings: frame t holds the observation *before* action t and the simulator state it
was rendered from, so an episode of T executed steps has T frames; the episode ends at the step whose ``info``
reports success (the env terminates there); ``next.reward`` is 1 on that last frame, ``next.done`` true there.
Demonstration seeds come from the stream ``"demos/" + task``, so the evaluation's layouts (stream ``task``) are
not the training demonstrations'. Deterministic per seed: the same settings give the same states and actions
(videos are compared by their source states, not their bytes).

Resuming: attempts already in ``.progress`` are not rerun, a task whose dataset has a matching marker is not
rewritten, and a half-written dataset never carries a final name.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gala_exp.synth.mini.sources.gr1 import ANNOTATIONS as REFERENCE_ANNOTATIONS
from gala_exp.synth.mini.sources.gr1 import gr00t_features, gr00t_modality
from gala_exp.contracts.gr1 import BODY_PARTS, ENV_STATE_KEY, STATE_44_GROUPS
from gala_exp.contracts.rollout import ACTION_STEPS, MAX_STEPS, die_with_parent, episode_seed, one_thread_per_worker
from gala_exp.envs.adapter import state_44

log = logging.getLogger(__name__)

__all__ = ["FPS", "MODALITY_GROUPS", "PARTS", "WAIST_PREFIX", "ActionNoise", "Knock", "Rollout", "from_44",
           "make_demos", "rollout"]

FPS = 20.0  # RoboCasa GR-1 data
#: RoboCasa-GR1 / GR00T modality.json: slices of the 44-d state and action (reference/gr1_tabletop_v2.0_meta).
MODALITY_GROUPS = STATE_44_GROUPS
#: the reference's annotation columns plus GR00T's coarse action (its "prefix: instruction" strings)
ANNOTATIONS = (*REFERENCE_ANNOTATIONS, "human.coarse_action")
#: The parts the suite observes and commands (GR1ArmsAndWaist); legs and neck stay zero in the 44-d vector.
PARTS = tuple(BODY_PARTS)
WAIST_PREFIX = "unlocked_waist: "
LANGUAGE_KEY = "annotation.human.coarse_action"
VIDEO_KEY = "observation.images.ego_view"
MARKER = "meta/sim_demos.json"
PROGRESS = ".progress"


def from_44(vec: np.ndarray, prefix: str = "action.") -> dict[str, np.ndarray]:
    """The inverse of :func:`gala_exp.envs.adapter.state_44` for the five parts: (..., 44) ->
    ``{prefix + part: (..., d)}``."""
    vec = np.asarray(vec)
    if vec.shape[-1] != 44:
        raise ValueError(f"expected a 44-d vector, got shape {vec.shape}")
    return {prefix + p: vec[..., slice(*MODALITY_GROUPS[p])].copy() for p in PARTS}


@dataclass(frozen=True)
class ActionNoise:
    """Disturbances of the *executed* joint targets while the recorded action stays the expert's (DART, Laskey et
    al. 2017): the demonstrations then visit states a little off the expert's path, labelled with where the expert
    would have the joints go — the corrections a cloned policy needs once its own errors take it off the path.

    Per disturbed attempt and per part in ``std`` (radians), an offset added to every joint target of that part:
    piecewise linear in time between knots every ``knot_steps`` steps, each knot drawn i.i.d. N(0, std^2) per
    joint, the first knot 0 (the episode starts on the path). ``fraction`` of the attempts are disturbed (drawn per
    attempt). The hands are not disturbed unless named. Offsets large enough to make the grasp miss are what make
    the expert's re-grasp (a lift that did not bring the can: open, back off, approach again) appear in the data.
    The draw depends only on the attempt's seed (its own stream), so a demonstration set stays deterministic.
    """

    std: Mapping[str, float]
    knot_steps: int = 16
    fraction: float = 1.0

    def __post_init__(self) -> None:
        bad = sorted(set(self.std) - set(PARTS))
        if bad:
            raise ValueError(f"ActionNoise.std names unknown parts {bad}; the parts are {list(PARTS)}")
        for k, v in self.std.items():
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"ActionNoise.std[{k!r}] must be finite and >= 0, got {v}")
        if int(self.knot_steps) < 1:
            raise ValueError(f"ActionNoise.knot_steps must be >= 1, got {self.knot_steps}")
        if not 0.0 <= float(self.fraction) <= 1.0:
            raise ValueError(f"ActionNoise.fraction must be in [0, 1], got {self.fraction}")

    def settings(self) -> dict:
        return {"std": {k: float(v) for k, v in sorted(self.std.items())}, "knot_steps": int(self.knot_steps),
                "fraction": float(self.fraction)}

    def offsets(self, seed: int, steps: int) -> dict[str, np.ndarray] | None:
        """``{"action.<part>": (steps, d)}`` for the attempt of ``seed``, or None when it is not disturbed."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xDA47]))
        if rng.random() >= float(self.fraction):
            return None
        k = int(self.knot_steps)
        n_knots = steps // k + 2
        t = np.arange(steps)
        out = {}
        for part in PARTS:  # a fixed order, so each part's draw does not depend on which others are named
            lo, hi = MODALITY_GROUPS[part]
            knots = rng.normal(0.0, 1.0, (n_knots, hi - lo))
            knots[0] = 0.0
            if part in self.std:
                x = np.arange(n_knots) * k
                out["action." + part] = np.stack([np.interp(t, x, knots[:, j]) for j in range(hi - lo)], 1) * float(
                    self.std[part])
        return out


@dataclass(frozen=True)
class Knock:
    """A disturbance of the *scene*: in ``fraction`` of the attempts, at a step drawn uniformly in ``steps``
    (inclusive), the object is knocked over towards a heading drawn uniformly (``TabletopScene.knock_over`` at
    ``spin`` rad/s) — what a cloned policy does in most of its failures (docs/results.md §5.1). The expert sees the
    can lying at its next chunk boundary and takes it with its top grasp (a failed side grasp first when the knock
    came mid-approach), so the kept demonstrations show the way back from a knocked-over can. Recorded actions are
    the expert's; the knock is in the saved simulator states. The draw depends only on the attempt's seed."""

    fraction: float = 1.0
    steps: tuple[int, int] = (24, 120)
    spin: float = 14.0

    def __post_init__(self) -> None:
        if not 0.0 <= float(self.fraction) <= 1.0:
            raise ValueError(f"Knock.fraction must be in [0, 1], got {self.fraction}")
        lo, hi = (int(x) for x in self.steps)
        if not 0 <= lo <= hi:
            raise ValueError(f"Knock.steps must be 0 <= first <= last, got {tuple(self.steps)}")
        if not (np.isfinite(self.spin) and self.spin > 0):
            raise ValueError(f"Knock.spin must be finite and > 0 (rad/s), got {self.spin}")
        object.__setattr__(self, "steps", (lo, hi))

    def settings(self) -> dict:
        return {"fraction": float(self.fraction), "steps": list(self.steps), "spin": float(self.spin)}

    def draw(self, seed: int) -> tuple[int, float] | None:
        """(step, heading) of the attempt of ``seed``'s knock, or None when it is not knocked."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4B0C]))
        if rng.random() >= float(self.fraction):
            return None
        return int(rng.integers(self.steps[0], self.steps[1] + 1)), float(rng.uniform(-np.pi, np.pi))


@dataclass
class Rollout:
    """One expert attempt: per executed step t, the observed ``states[t]`` (44-d), ``actions[t]`` (44-d) and the
    simulator state ``sim_states[t]`` the step started from. With :class:`ActionNoise`, ``executed[t]`` (44-d) is
    what was sent to the env (``actions[t]``, the label, plus the disturbance) and ``regrasps`` counts the expert's
    re-grasps; with :class:`Knock`, ``knocked_at`` is the step (0-based) before which the object was knocked."""

    task: str
    attempt: int
    seed: int
    success: bool
    steps: int
    instruction: str
    states: np.ndarray | None = None
    actions: np.ndarray | None = None
    sim_states: np.ndarray | None = None
    seconds: float = 0.0
    error: str | None = None
    executed: np.ndarray | None = None
    disturbed: bool = False
    regrasps: int = 0
    knocked_at: int | None = None

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {k: getattr(self, k) for k in ("task", "attempt", "seed", "success", "steps", "instruction",
                                              "seconds", "error", "disturbed", "regrasps", "knocked_at")}
        arrays = {k: getattr(self, k) for k in _ARRAYS if getattr(self, k) is not None}
        tmp = path.with_name(path.name + f".tmp-{os.getpid()}.npz")
        np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays)
        os.replace(tmp, path)

    @classmethod
    def load(cls, path: Path, *, arrays: bool = True) -> Rollout:
        with np.load(path) as f:
            meta = json.loads(str(f["meta"]))
            data = {k: f[k] for k in _ARRAYS if arrays and k in f.files}
        return cls(**meta, **data)


_ARRAYS = ("states", "actions", "sim_states", "executed")


def rollout(env, expert, *, task: str, attempt: int, seed: int, max_steps: int = MAX_STEPS,
            action_steps: int = ACTION_STEPS, noise: ActionNoise | None = None, knock: Knock | None = None) -> Rollout:
    """Run the expert on ``env`` from the layout of ``seed`` (module docstring, phase 1); with ``noise``, the
    executed targets are disturbed and the expert's own targets recorded as the actions; with ``knock``, the object
    is knocked over once (:class:`Knock`)."""
    start = time.time()
    obs, _ = env.reset(seed=seed)
    bind = getattr(expert, "bind_env", None)
    if bind is None:
        raise TypeError(f"{type(expert).__name__} has no bind_env(env): demonstrations need the scripted expert "
                        "(policy=scripted), which reads the simulator's state")
    bind(env)
    expert.reset(seed=seed)
    instruction = str(obs.get(LANGUAGE_KEY, ""))
    offsets = noise.offsets(seed, max_steps) if noise is not None else None
    hit = knock.draw(seed) if knock is not None else None
    states, actions, sims, executed = [], [], [], []
    success, done = False, False
    while len(actions) < max_steps and not (success or done):
        chunk = expert.get_action(obs)
        for i in range(action_steps):
            if len(actions) >= max_steps:
                break
            act = {k: np.asarray(v[i]) for k, v in chunk.items()}
            t = len(actions)
            if hit is not None and t == hit[0]:
                getattr(env, "unwrapped", env).scene.knock_over(hit[1], knock.spin)  # velocities only: this step's saved state shows it falling
            states.append(state_44(obs, prefix="state."))
            actions.append(state_44(act, prefix="action."))
            sims.append(np.asarray(env.get_sim_state(), dtype=np.float64).copy())
            if offsets is not None:
                act = {k: (v + offsets[k][t].astype(v.dtype) if k in offsets else v) for k, v in act.items()}
                executed.append(state_44(act, prefix="action."))
            obs, _r, terminated, truncated, info = env.step(act)
            if bool(info.get("success", False)):
                success = True
            if success or terminated or truncated:
                done = True
                break
    regrasps = sum(1 for ph in getattr(expert, "log", ()) if ph == "regrasp")
    r = Rollout(task, attempt, seed, success, len(actions), instruction, seconds=time.time() - start,
                disturbed=offsets is not None, regrasps=int(regrasps),
                knocked_at=hit[0] if hit is not None and hit[0] < len(actions) else None)
    if success:
        r.states, r.actions, r.sim_states = np.stack(states), np.stack(actions), np.stack(sims)
        if offsets is not None:
            r.executed = np.stack(executed)
    return r


#: the names of the privileged per-frame environment state (``ENV_STATE_KEY``, from contracts.gr1): what a policy
#: that sees the simulator would know. *Reading*: the can's centre and the receptacle's centre, world frame,
#: metres — not part of RoboCasa's data, and never read by the image-based recipe.
ENV_STATE_NAMES = ("object_x", "object_y", "object_z", "receptacle_x", "receptacle_y", "receptacle_z")


def environment_state(env) -> np.ndarray:
    """(6,) float64 :data:`ENV_STATE_NAMES` of ``env``'s current simulator state (``env.environment_state()``)."""
    v = np.asarray(env.environment_state(), dtype=np.float64).reshape(-1)
    if v.shape != (len(ENV_STATE_NAMES),) or not np.all(np.isfinite(v)):
        raise ValueError(f"environment_state: expected {len(ENV_STATE_NAMES)} finite values, got {v}")
    return v


def _features(image_size: int) -> dict[str, dict]:
    video = {"dtype": "video", "shape": [image_size, image_size, 3], "names": ["height", "width", "channel"]}
    feats = gr00t_features(video, ANNOTATIONS)
    out = {}
    for k, v in feats.items():  # beside the 44-d state, after the reference's columns
        out[k] = v
        if k == "observation.state":
            out[ENV_STATE_KEY] = {"dtype": "float64", "shape": [len(ENV_STATE_NAMES)], "names": list(ENV_STATE_NAMES)}
    return out


def _modality() -> dict:
    return gr00t_modality(ANNOTATIONS)


# ---------------------------------------------------------------------------------------------------- workers
_W: dict[str, Any] = {}


def _init(env_factory, expert, render_factory) -> None:
    die_with_parent()
    one_thread_per_worker()
    _W.clear()
    _W.update(env_factory=env_factory, expert=expert, render_factory=render_factory, envs={})


def _env(task: str, render: bool):
    key = (task, render)
    if key not in _W["envs"]:
        factory = _W["render_factory"] if render else _W["env_factory"]
        _W["envs"][key] = factory(task)
    return _W["envs"][key]


def _attempt_job(task: str, attempt: int, seed: int, path: str, max_steps: int, action_steps: int,
                 noise: ActionNoise | None = None, knock: Knock | None = None) -> dict:
    try:
        r = rollout(_env(task, False), _W["expert"], task=task, attempt=attempt, seed=seed, max_steps=max_steps,
                    action_steps=action_steps, noise=noise, knock=knock)
    except Exception as exc:  # noqa: BLE001 - an attempt that raises is a failed attempt, recorded with its error
        env = _W["envs"].pop((task, False), None)
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001
                pass
        r = Rollout(task, attempt, seed, False, 0, "", error=f"{type(exc).__name__}: {exc}")
    r.save(Path(path))
    return {"task": task, "attempt": attempt, "success": r.success, "steps": r.steps, "error": r.error,
            "regrasps": r.regrasps}


def render_rollout(env, r: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """(T, H, W, 3) uint8: the ego view of every saved simulator state of ``r`` (phase 2), and (T, 6) float64: the
    :func:`environment_state` of each."""
    env.reset(seed=r.seed)
    frames, env_states = [], []
    for s in r.sim_states:
        env.set_sim_state(s)
        frames.append(np.asarray(env.render_ego(), dtype=np.uint8))
        env_states.append(environment_state(env))
    return np.stack(frames), np.stack(env_states)


def _write_job(task: str, attempts: list[str], final: str, image_size: int, marker: dict) -> dict:
    from gala_exp.lerobot.writer import LeRobotWriter

    start = time.time()
    final_p = Path(final)
    for stale in final_p.parent.glob(f".building-{final_p.name}-*"):  # a killed earlier writer's half dataset
        shutil.rmtree(stale, ignore_errors=True)
    building = final_p.parent / f".building-{final_p.name}-{os.getpid()}"
    env = _env(task, True)
    frames = 0
    with LeRobotWriter.create(building, fps=FPS, features=_features(image_size),
                              robot_type="GR1ArmsAndWaistFourierHands", version="v2.0", modality=_modality(),
                              default_features=("timestamp", "episode_index", "index", "task_index"),
                              show_progress=False) as w:
        for path in attempts:
            r = Rollout.load(Path(path))
            video, env_state = render_rollout(env, r)
            T = r.steps
            reward, done = np.zeros(T), np.zeros(T, dtype=bool)
            reward[-1], done[-1] = 1.0, True
            w.add_episode({"observation.state": r.states, ENV_STATE_KEY: env_state, "action": r.actions,
                           "next.reward": reward, "next.done": done}, videos={VIDEO_KEY: video}, task=r.instruction,
                          annotations={"annotation.human.action.task_description": r.instruction,
                                       "annotation.human.validity": "valid",
                                       "annotation.human.coarse_action": WAIST_PREFIX + r.instruction})
            frames += T
    (building / MARKER).write_text(json.dumps(marker, indent=2))
    if final_p.exists():
        shutil.rmtree(final_p)
    os.replace(building, final_p)
    return {"task": task, "episodes": len(attempts), "frames": frames, "seconds": time.time() - start}


# ---------------------------------------------------------------------------------------------------- driver
def _render_version() -> dict:
    """What the frames depend on beyond the states: the scene's visual-mesh budget and decimation version (a
    dataset rendered otherwise is re-rendered from its saved states; the expert's attempts are reused)."""
    from gala_exp.envs.scene import DECIMATION_VERSION, VISUAL_MAX_FACES

    return {"visual_max_faces": VISUAL_MAX_FACES, "decimation": DECIMATION_VERSION}


def _dir_name(task: str) -> str:
    return task.rsplit("/", 1)[-1]


def _marker(task: str, settings: Mapping[str, Any], attempts: Sequence[int]) -> dict:
    return {"task": task, **settings, "kept_attempts": list(attempts)}


def make_demos(tasks: Sequence[str], root: str | os.PathLike, *, env_factory: Callable[[str], Any],
               render_factory: Callable[[str], Any], expert: Any, episodes_per_task: int = 8,
               max_attempts_per_task: int | None = None, seed: int = 0, max_steps: int = MAX_STEPS,
               action_steps: int = ACTION_STEPS, image_size: int = 128, workers: int = 0, progress: bool = True,
               mp_context: str = "spawn", noise: ActionNoise | Mapping[str, Any] | None = None,
               knock: Knock | Mapping[str, Any] | None = None) -> dict:
    """Make (or resume) the demonstrations (module docstring). Returns per-task figures and totals.

    Args:
        env_factory: ``task -> env`` without a renderer (phase 1); render_factory: ``task -> env`` with the ego view
            at ``image_size`` (phase 2); both picklable, as ``protocol.evaluate``'s.
        expert: the scripted expert (``bind_env``, ``reset``, ``get_action``), pickled into each worker.
        max_attempts_per_task: None = 4 x episodes_per_task; fewer successes than asked is logged as a warning.
        noise: :class:`ActionNoise` (or its keyword arguments) to disturb the executed targets; part of the
            settings the attempts and datasets are keyed by (a root made without it is not reused with it).
        knock: :class:`Knock` (or its keyword arguments): knock the object over once per attempt; keyed as ``noise``.
    """
    if noise is not None and not isinstance(noise, ActionNoise):
        noise = ActionNoise(**dict(noise))
    if knock is not None and not isinstance(knock, Knock):
        knock = Knock(**{k: tuple(v) if k == "steps" else v for k, v in dict(knock).items()})
    if episodes_per_task < 1:
        raise ValueError(f"episodes_per_task must be >= 1, got {episodes_per_task}")
    tasks = list(tasks)
    if not tasks or len(set(tasks)) != len(tasks):
        raise ValueError(f"tasks must be distinct and non-empty, got {tasks}")
    max_attempts = int(max_attempts_per_task or 4 * episodes_per_task)
    if max_attempts < episodes_per_task:
        raise ValueError(f"max_attempts_per_task ({max_attempts}) < episodes_per_task ({episodes_per_task})")
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    settings = {"seed": int(seed), "episodes_per_task": int(episodes_per_task), "max_steps": int(max_steps),
                "action_steps": int(action_steps), "image_size": int(image_size), "fps": FPS,
                "environment_state": list(ENV_STATE_NAMES), "render": _render_version()}
    if noise is not None:  # absent without noise: roots made before it existed stay valid
        settings["noise"] = noise.settings()
    if knock is not None:
        settings["knock"] = knock.settings()
    prog = root / PROGRESS
    settings_file = prog / "settings.json"
    keyed = {k: settings[k] for k in ("seed", "max_steps", "action_steps", "noise", "knock") if k in settings}  # what an
    # attempt's outcome depends on
    if settings_file.exists() and json.loads(settings_file.read_text()) != keyed:
        raise ValueError(f"{prog} holds attempts made with other settings ({settings_file.read_text()}, now "
                         f"{keyed}): use another root or delete {prog}")
    prog.mkdir(exist_ok=True)
    settings_file.write_text(json.dumps(keyed))

    def attempt_path(task: str, a: int) -> Path:
        return prog / _dir_name(task) / f"attempt_{a:04d}.npz"

    outcome: dict[str, dict[int, bool]] = {t: {} for t in tasks}
    for t in tasks:
        for a in range(max_attempts):
            p = attempt_path(t, a)
            if p.exists():
                outcome[t][a] = Rollout.load(p, arrays=False).success

    def kept(t: str) -> list[int] | None:
        """The first episodes_per_task successes in attempt order, once every earlier attempt is known."""
        out = []
        for a in range(max_attempts):
            if a not in outcome[t]:
                return None
            if outcome[t][a]:
                out.append(a)
                if len(out) == episodes_per_task:
                    return out
        return out  # attempts exhausted

    def next_attempts(t: str, running: set[int]) -> list[int]:
        """Attempts to start for task t: enough unknown ones that, if all succeed, the quota is met."""
        if kept(t) is not None:
            return []
        known_ok = sum(1 for a, ok in outcome[t].items() if ok)
        pending = [a for a in range(max_attempts) if a not in outcome[t] and a not in running]
        last_ok = max((a for a, ok in outcome[t].items() if ok), default=-1)
        need = max(episodes_per_task - known_ok - len(running), 0)
        # gaps before a known success must be known (the kept set is the first successes in attempt order)
        return [a for a in pending if a < last_ok] + [a for a in pending if a > last_ok][:need]

    from tqdm.auto import tqdm

    done_tasks = {t for t in tasks if _complete(root / _dir_name(t), _marker(t, settings, kept(t) or []))
                  and kept(t) is not None}
    todo = [t for t in tasks if t not in done_tasks]
    bar = tqdm(total=len(todo) * episodes_per_task, desc="expert demonstrations (kept)", unit="demo",
               disable=not progress)
    bar.update(sum(min(episodes_per_task, sum(outcome[t].values())) for t in todo))
    figures: dict[str, dict] = {}
    start = time.time()
    args = (env_factory, expert, render_factory)
    if workers > 0 and todo:
        import multiprocessing as mp
        from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

        pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(mp_context), initializer=_init,
                                   initargs=args)
    else:
        pool = None
        _init(*args)
    try:
        # phase 1: attempts
        running: dict[Any, tuple[str, int]] = {}
        while True:
            for t in todo:
                busy = {a for (tt, a) in running.values() if tt == t}
                for a in next_attempts(t, busy):
                    job = (t, a, episode_seed(seed, "demos/" + t, a), str(attempt_path(t, a)), max_steps,
                           action_steps, noise, knock)
                    if pool is None:
                        res = _attempt_job(*job)
                        outcome[t][a] = res["success"]
                        bar.update(int(res["success"]))
                    else:
                        running[pool.submit(_attempt_job, *job)] = (t, a)
                    if pool is not None and len(running) >= 2 * workers:
                        break
            if pool is None:
                if all(kept(t) is not None for t in todo):
                    break
                continue
            if not running:
                break
            finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in finished:
                t, a = running.pop(fut)
                res = fut.result()
                outcome[t][a] = res["success"]
                bar.update(int(res["success"]) if sum(outcome[t].values()) <= episodes_per_task else 0)
        bar.close()
        # phase 2: render + write
        jobs = []
        for t in todo:
            ks = kept(t) or []
            if len(ks) < episodes_per_task:
                log.warning("%s: %d of %d demonstrations after %d attempts (the expert's success rate is too low "
                            "for this quota: raise max_attempts_per_task)", t, len(ks), episodes_per_task,
                            max_attempts)
            if not ks:
                figures[t] = {"episodes": 0, "frames": 0}
                continue
            jobs.append((t, [str(attempt_path(t, a)) for a in ks], str(root / _dir_name(t)), int(image_size),
                         _marker(t, settings, ks)))
        wbar = tqdm(total=len(jobs), desc="rendering + writing datasets", unit="task", disable=not progress)
        if pool is None:
            for j in jobs:
                figures[j[0]] = _write_job(*j)
                wbar.update(1)
        else:
            futs = [pool.submit(_write_job, *j) for j in jobs]
            for f in futs:
                r = f.result()
                figures[r["task"]] = r
                wbar.update(1)
        wbar.close()
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        else:
            for env in _W.get("envs", {}).values():
                env.close()
            _W.clear()
    for t in tasks:
        n_att = len(outcome[t])
        ok = sum(outcome[t].values())
        figures.setdefault(t, {"episodes": len(kept(t) or []), "reused": True})
        if noise is not None or knock is not None:  # how many kept demonstrations show a recovery (a re-grasp)
            ks = [Rollout.load(attempt_path(t, a), arrays=False) for a in kept(t) or []]
            figures[t]["with_regrasp"] = sum(r.regrasps > 0 for r in ks)
            if knock is not None:
                figures[t]["knocked"] = sum(r.knocked_at is not None for r in ks)
        figures[t].update(attempts=n_att, successes=ok, success_rate=ok / n_att if n_att else float("nan"))
    total = {"tasks": len(tasks), "episodes": int(sum(f.get("episodes", 0) for f in figures.values())),
             "frames": int(sum(f.get("frames", 0) for f in figures.values())), "seconds": time.time() - start,
             "root": str(root)}
    (root / "sim_demos.json").write_text(json.dumps({"settings": settings, "tasks": figures, "total": total},
                                                    indent=2, default=str))
    return {"total": total, "tasks": figures}


def _complete(path: Path, marker: Mapping[str, Any]) -> bool:
    m = path / MARKER
    if not (m.exists() and (path / "meta" / "info.json").exists()):
        return False
    try:
        return json.loads(m.read_text()) == dict(marker)
    except (OSError, ValueError):
        return False


def digest(root: str | os.PathLike) -> str:
    """A sha256 over every dataset's states and actions (parquet columns), for determinism checks."""
    import pyarrow.parquet as pq

    h = hashlib.sha256()
    for p in sorted(Path(root).glob("*/data/chunk-*/episode_*.parquet")):
        t = pq.read_table(p, columns=["observation.state", "action"])
        for col in ("observation.state", "action"):
            h.update(np.asarray(t.column(col).to_pylist(), dtype=np.float64).tobytes())
    return h.hexdigest()
