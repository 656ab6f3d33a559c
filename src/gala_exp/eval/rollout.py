"""App. C's closed-loop protocol: :func:`evaluate` a policy on simulated tasks, per-task success and their mean.

::

    for task in tasks, episode in range(episodes):            (in worker processes when workers > 0)
        gala_exp.contracts.rollout.run_episode(env, policy, ...)   the rollout step: reset with the episode's seed,
                                                                   chunks of 16 executed whole, success OR-ed
    -> episodes.jsonl (one line per episode, appended as it ends) -> per_task.{md,csv}, success.png, metrics.json,
       failures.{md,csv} (how far the failed episodes got, from an env's episode_milestones(), where it has one)

The step's *readings* are in :mod:`gala_exp.contracts.rollout`. An episode whose env (or policy) raises is recorded as a
failure with its error and counts in n; a policy server that stops answering aborts the evaluation instead
(:class:`~gala_exp.policies.server.PolicyServerTimeout`), since every later episode would fail the same way.
An env with ``skip_next_frame()`` (the embedded suite) renders only the steps after which the policy is queried
(the last of each chunk), except in the episodes recorded as video; the policy sees the same observations.

Resuming: ``episodes.jsonl`` in ``out_dir`` is append-only, one complete JSON line per finished episode, written by
the main process alone; a torn last line (a kill mid-write) is dropped. Running again with the same settings skips
the (task, episode) pairs already there, so a killed evaluation continues where it stopped; other settings are
refused (``eval_config.json``). Each episode's seed depends only on (seed, task, episode), so serial and parallel
runs of a deterministic policy give the same records.

Light on purpose: numpy, gymnasium's API and the stdlib. matplotlib (the plot), PyAV (videos) and tqdm (the
progress bar) are imported lazily, and each is skipped with a warning where missing, so this module runs inside
RoboCasa's own environment (:mod:`gala_exp.eval.robocasa`).
"""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import re
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gala_exp.contracts.rollout import (ACTION_STEPS, MAX_STEPS, EpisodeResult, describe_policy, die_with_parent,
                                       episode_seed, one_thread_per_worker, run_episode)

log = logging.getLogger(__name__)

__all__ = ["EvaluationAborted", "FAILURE_STAGES", "captioned", "describe_policy", "evaluate", "failure_modes",
           "failure_stage", "load_records", "short_name", "summarize", "wilson_interval", "write_failure_modes",
           "write_outputs"]

EPISODES_FILE = "episodes.jsonl"
CONFIG_FILE = "eval_config.json"
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


def short_name(task: str) -> str:
    """``gr1_unified/PnPCanToDrawerClose_GR1ArmsAndWaistFourierHands_Env`` -> ``PnPCanToDrawerClose``."""
    return task.split("/")[-1].removesuffix("_GR1ArmsAndWaistFourierHands_Env")


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95% by default); (0, 1) when n = 0."""
    if n <= 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def _slug(text: str, n: int = 60) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")[:n] or "no_instruction"


# ---------------------------------------------------------------------------------------------------- workers
_WORKER: dict[str, Any] = {}


def _init_worker(env_factory: Callable[[str], Any], policy: Any, settings: dict) -> None:
    die_with_parent()
    one_thread_per_worker()
    _WORKER.clear()
    _WORKER.update(env_factory=env_factory, policy=policy() if _is_factory(policy) else policy, envs={},
                   settings=settings)


def _is_factory(policy: Any) -> bool:
    return callable(policy) and not hasattr(policy, "get_action")


CAPTION_MIN_WIDTH = 256  # frames narrower than this are enlarged (nearest) so the caption's text fits


def captioned(frames: Sequence[np.ndarray], instruction: str, success_step: int | None) -> list[np.ndarray]:
    """Each frame with a caption bar under it: the instruction, then ``step t`` and the outcome so far — "success
    at step k" (green) from that step on, else "no success yet" / at the end "failure" (red). Frame ``t`` is the
    observation after ``t`` env steps (0: the reset). Without Pillow (RoboCasa's env) the frames pass unchanged."""
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError:
        return list(frames)
    if not len(frames):
        return []
    h, w = np.asarray(frames[0]).shape[:2]
    scale = max(1, -(-CAPTION_MIN_WIDTH // w))
    W = w * scale
    import textwrap

    font = ImageFont.load_default()
    head, sep, rest = instruction.partition(": ")
    if sep and " " not in head:  # GR00T's "unlocked_waist: <instruction>": the prefix is not the instruction
        instruction = rest
    lines = textwrap.wrap(instruction, max(8, W // 6))[:2] or [""]
    bar = 14 * len(lines) + 16
    last = len(frames) - 1
    out = []
    for t, f in enumerate(frames):
        img = Image.new("RGB", (W, h * scale + bar), (255, 255, 255))
        img.paste(Image.fromarray(np.asarray(f, np.uint8)).resize((W, h * scale), Image.NEAREST), (0, 0))
        d = ImageDraw.Draw(img)
        for i, line in enumerate(lines):
            d.text((3, h * scale + 2 + 14 * i), line, fill=(0, 0, 0), font=font)
        if success_step is not None and t >= success_step:
            status, colour = f"success at step {success_step}", (0, 140, 0)
        elif t == last:
            status, colour = "failure", (200, 0, 0)
        else:
            status, colour = "no success yet", (90, 90, 90)
        d.text((3, h * scale + 2 + 14 * len(lines)), f"step {t}  {status}", fill=colour, font=font)
        out.append(np.asarray(img))
    return out


def _write_video(path: Path, frames: list[np.ndarray], fps: float) -> str | None:
    try:
        from gala_exp.lerobot.video import encode_video
    except ImportError as exc:  # RoboCasa's environment without PyAV / pyarrow
        log.warning("no video written (%s): pip install av pyarrow", exc)
        return None
    arr = np.stack(frames).astype(np.uint8)
    h, w = arr.shape[1] - arr.shape[1] % 2, arr.shape[2] - arr.shape[2] % 2  # yuv420p needs even sizes
    encode_video(path, np.ascontiguousarray(arr[:, :h, :w]), fps)
    return str(path)


#: a served policy's failures (names: the server module is not imported here): they abort the evaluation, which
#: would otherwise record every remaining episode as a failure and write a 0% table
POLICY_SERVER_ERRORS = ("PolicyServerError", "PolicyServerTimeout")


class EvaluationAborted(RuntimeError):
    """The policy server answered an error or nothing: no table is written; the run resumes from episodes.jsonl."""


def _episode_job(task: str, episode: int) -> dict:
    """Run one episode in this process's worker state. An exception of the env or the episode (a physics blow-up)
    is a recorded failed episode; one of the policy server aborts (:class:`EvaluationAborted`)."""
    w, st = _WORKER, _WORKER["settings"]
    want_video = (st["videos_per_task"] < 0 or episode < st["videos_per_task"]) and st["video_key"] is not None
    start = time.time()
    try:
        env = w["envs"].get(task)
        if env is None:
            env = w["envs"][task] = w["env_factory"](task)
        rec, frames = run_episode(env, w["policy"], task=task, episode=episode, seed=st["seed"],
                                  max_steps=st["max_steps"], action_steps=st["action_steps"],
                                  video_key=st["video_key"] if want_video else None, language_key=st["language_key"])
    except Exception as exc:
        if type(exc).__name__ in POLICY_SERVER_ERRORS:  # the policy is gone or broken: abort, record nothing
            raise EvaluationAborted(f"evaluation aborted at {task} episode {episode}: {type(exc).__name__}: {exc}. "
                                    f"The episodes finished so far are in {Path(st['out_dir']) / EPISODES_FILE}; "
                                    "fix the server and rerun the same command to resume") from None
        bad = w["envs"].pop(task, None)
        try:
            if bad is not None:
                bad.close()
        except Exception:  # noqa: BLE001
            pass
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return asdict(EpisodeResult(task, episode, episode_seed(st["seed"], task, episode), False, error=tb,
                                    seconds=time.time() - start))
    if frames:
        name = f"ep{episode:03d}_{'success' if rec.success else 'failure'}_{_slug(rec.instruction)}.mp4"
        try:
            frames = captioned(frames, rec.instruction, rec.success_step)
            rec.video = _write_video(Path(st["out_dir"]) / "videos" / short_name(task) / name, frames, st["fps"])
        except Exception as exc:  # noqa: BLE001 - a video is a picture of the result, not the result
            log.warning("video of %s episode %d not written: %s", task, episode, exc)
    return asdict(rec)


# ---------------------------------------------------------------------------------------------------- records
def load_records(path: str | Path, *, repair: bool = False) -> list[dict]:
    """Every complete line of an episodes.jsonl; a torn last line is ignored (and cut off when ``repair``)."""
    path = Path(path)
    if not path.exists():
        return []
    data = path.read_bytes()
    good_end = data.rfind(b"\n") + 1
    records = []
    for line in data[:good_end].splitlines():
        if line.strip():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                log.warning("%s: skipping an unreadable line", path)
    if good_end < len(data):
        log.warning("%s: dropping a torn last line (%d bytes) from an interrupted run", path, len(data) - good_end)
        if repair:
            with path.open("r+b") as fh:
                fh.truncate(good_end)
    return records


def _append(path: Path, record: dict) -> None:
    line = (json.dumps(record, sort_keys=True) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)  # one write of one whole line: readers never see half a record (a kill aside)
        os.fsync(fd)
    finally:
        os.close(fd)


class _Progress:
    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self.bar = None
        self.n, self.total, self.enabled = initial, total, enabled
        if enabled:
            try:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, initial=initial, desc="episodes", unit="ep", dynamic_ncols=True)
            except ImportError:
                pass

    def update(self, successes: int) -> None:
        self.n += 1
        if self.bar is not None:
            self.bar.set_postfix(success=successes)
            self.bar.update(1)
        elif self.enabled:
            print(f"\repisodes {self.n}/{self.total} (successes {successes})", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            print(file=sys.stderr)


# ---------------------------------------------------------------------------------------------------- evaluate
def evaluate(policy: Any, tasks: Sequence[str], episodes: int = 50, max_steps: int = MAX_STEPS,
             action_steps: int = ACTION_STEPS, seed: int = 0, *, env_factory: Callable[[str], Any],
             out_dir: str | Path, workers: int = 0, videos_per_task: int = 1, video_key: str | None = "video.ego_view",
             language_key: str = "annotation.human.coarse_action", fps: float = 20.0, progress: bool = True,
             mp_context: str = "spawn", reference: Mapping[str, float] | None = None,
             identity: Mapping[str, Any] | None = None) -> dict:
    """Run App. C's protocol and write its outputs in ``out_dir``; returns the metrics dict of metrics.json.

    Args:
        policy: a Policy (``get_action``, ``get_modality_config``, ``reset``) or a zero-argument factory of one;
            with ``workers > 0`` it is pickled into each worker (a PolicyClient reconnects there).
        tasks: task ids ``env_factory`` understands (e.g. the 24 RoboCasa ``gr1_unified/...`` ids).
        episodes: per task (App. C: 50). max_steps: env steps per episode (App. C: 720).
        action_steps: actions executed per chunk (App. C: 16).
        env_factory: ``task -> gymnasium env``, picklable (a module-level class or function); each worker keeps
            one env per task and rebuilds it after it raised.
        workers: 0 = in this process; N = N worker processes (``mp_context``: spawn, safe with EGL and ZMQ).
        videos_per_task: the first this many episodes of each task are recorded from ``video_key`` (at ``fps``);
            -1 records every episode (as GR00T's evaluations do), each with the instruction and the outcome
            drawn under the frames (:func:`captioned`).
        reference: optional published success rate per task, shown beside ours in the table.
        identity: what is evaluated (e.g. ``{"checkpoint": path, "sha256": ...}``), recorded in ``eval_config.json``
            beside the protocol, the package versions and the git commit; default: :func:`describe_policy`.
    """
    if episodes < 1 or max_steps < 1 or action_steps < 1:
        raise ValueError(f"episodes, max_steps and action_steps must be >= 1 (got {episodes}, {max_steps}, "
                         f"{action_steps})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    settings = {"seed": int(seed), "max_steps": int(max_steps), "action_steps": int(action_steps),
                "videos_per_task": int(videos_per_task), "video_key": video_key, "language_key": language_key,
                "fps": float(fps), "out_dir": str(out)}
    protocol = {k: settings[k] for k in ("seed", "max_steps", "action_steps")}
    cfg_path = out / CONFIG_FILE
    identity = dict(identity) if identity is not None else describe_policy(policy)
    if cfg_path.exists():
        earlier = json.loads(cfg_path.read_text())
        before = earlier.get("protocol", {})
        was = earlier.get("policy") or {}
        sampling = {"weights": "state_dict", "noise_scale": 1.0, "num_steps": None}  # a model's other settings
        if ("sha256" in was and "sha256" in identity and was["sha256"] != identity["sha256"]) or any(
                was.get(k, d) != identity.get(k, d) for k, d in sampling.items()):
            raise ValueError(f"{out} holds episodes of another policy ({was}, now {identity}): use another out_dir, "
                             f"or delete {EPISODES_FILE} to start over")
        if before != protocol:
            raise ValueError(f"{out} holds episodes of another protocol ({before}, now {protocol}): use another "
                             f"out_dir, or delete {EPISODES_FILE} to start over")
    from gala_exp.provenance import git_sha, package_versions

    record = {"protocol": protocol, "tasks": list(tasks), "episodes": int(episodes),
              "policy": identity,
              "versions": package_versions(), "git_sha": git_sha(Path(__file__).resolve().parents[3])}
    cfg_path.write_text(json.dumps(record, indent=2, default=str))

    jsonl = out / EPISODES_FILE
    done = {(r["task"], int(r["episode"])) for r in load_records(jsonl, repair=True)}
    todo = [(t, e) for t in tasks for e in range(episodes) if (t, e) not in done]
    total = len(tasks) * episodes
    if done:
        log.info("resuming %s: %d of %d episodes already recorded", jsonl, total - len(todo), total)
    successes = 0
    bar = _Progress(total, total - len(todo), progress)
    try:
        if workers <= 0:
            _init_worker(env_factory, policy, settings)
            try:
                for t, e in todo:
                    rec = _episode_job(t, e)
                    _append(jsonl, rec)
                    successes += bool(rec["success"])
                    bar.update(successes)
            finally:
                for env in _WORKER.get("envs", {}).values():
                    env.close()
                _WORKER.clear()
        elif todo:
            import multiprocessing as mp
            from concurrent.futures import ProcessPoolExecutor, as_completed

            with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=mp.get_context(mp_context),
                                     initializer=_init_worker, initargs=(env_factory, policy, settings)) as pool:
                futures = [pool.submit(_episode_job, t, e) for t, e in todo]
                try:
                    for fut in as_completed(futures):
                        rec = fut.result()
                        _append(jsonl, rec)
                        successes += bool(rec["success"])
                        bar.update(successes)
                except BaseException:
                    for f in futures:
                        f.cancel()
                    raise
    finally:
        bar.close()
    records = [r for r in load_records(jsonl) if r["task"] in set(tasks) and int(r["episode"]) < episodes]
    summary = summarize(records, tasks)
    metrics = write_outputs(summary, out, protocol={**protocol, "episodes": int(episodes)}, reference=reference)
    write_failure_modes(failure_modes(records, tasks), out)
    return metrics


# ---------------------------------------------------------------------------------------------------- outputs
@dataclass
class TaskSummary:
    task: str
    n: int
    successes: int
    errors: int
    rate: float
    low: float
    high: float
    instructions: list[str] = field(default_factory=list)


def _records_by_task(records: Sequence[Mapping[str, Any]], tasks: Sequence[str]) -> dict[str, list]:
    """``task -> its records in episode order`` for each of ``tasks``, the first record per (task, episode) only
    (a resumed run may have appended an episode twice)."""
    seen: dict[tuple[str, int], Mapping[str, Any]] = {}
    for r in records:
        seen.setdefault((r["task"], int(r["episode"])), r)
    return {t: [r for (tt, _), r in sorted(seen.items()) if tt == t] for t in tasks}


def summarize(records: Sequence[Mapping[str, Any]], tasks: Sequence[str]) -> list[TaskSummary]:
    """Per-task n, successes, errors, rate and Wilson 95% interval (first record per (task, episode) wins)."""
    out = []
    for t, rs in _records_by_task(records, tasks).items():
        k = sum(bool(r["success"]) for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        out.append(TaskSummary(t, len(rs), k, sum(r.get("error") is not None for r in rs),
                               k / len(rs) if rs else math.nan, lo, hi,
                               sorted({r.get("instruction", "") for r in rs if r.get("instruction")})))
    return out


def write_outputs(summary: Sequence[TaskSummary], out_dir: str | Path, *, protocol: Mapping[str, Any] | None = None,
                  reference: Mapping[str, float] | None = None) -> dict:
    """``per_task.md``, ``per_task.csv``, ``success.png`` (bars with Wilson intervals) and ``metrics.json``."""
    out = Path(out_dir)
    rated = [s for s in summary if s.n > 0]
    mean = float(np.mean([s.rate for s in rated])) if rated else math.nan  # App. C: unweighted over tasks
    ref = dict(reference or {})
    with (out / "per_task.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["task", "n", "successes", "errors", "success_rate", "wilson95_low", "wilson95_high",
                    "reference_success_rate"])
        for s in summary:
            w.writerow([s.task, s.n, s.successes, s.errors, s.rate, s.low, s.high, ref.get(s.task, "")])
    head = ["task", "n", "success rate", "Wilson 95%", "errors"] + (["published"] if ref else [])
    lines = ["# Closed-loop success per task", "",
             f"Protocol: {json.dumps(dict(protocol or {}))}; mean = unweighted over tasks (App. C).", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in summary:
        cells = [short_name(s.task), str(s.n), "n/a" if s.n == 0 else f"{s.rate:.3f}",
                 f"[{s.low:.3f}, {s.high:.3f}]", str(s.errors)]
        if ref:
            cells.append(f"{ref[s.task]:.3f}" if s.task in ref else "")
        lines.append("| " + " | ".join(cells) + " |")
    mean_cells = ["**mean**", str(sum(s.n for s in summary)), f"**{mean:.3f}**", "", str(sum(s.errors for s in summary))]
    if ref:
        common = [ref[s.task] for s in summary if s.task in ref]
        mean_cells.append(f"{np.mean(common):.3f}" if common else "")
    lines.append("| " + " | ".join(mean_cells) + " |")
    (out / "per_task.md").write_text("\n".join(lines) + "\n")
    _plot(summary, out / "success.png", mean)
    metrics = {"success_rate_mean": mean, "episodes": int(sum(s.n for s in summary)),
               "successes": int(sum(s.successes for s in summary)),  # a sweep's pooled Wilson interval reads it
               "errors": int(sum(s.errors for s in summary)),
               **{f"success_rate/{short_name(s.task)}": s.rate for s in summary}}
    record = {"status": "ok", "metrics": metrics, "protocol": dict(protocol or {}),
              "per_task": [asdict(s) for s in summary]}
    text = json.dumps(record, indent=2, default=str).replace("NaN", '"nan"')
    tmp = out / ".metrics.json.tmp"
    tmp.write_text(text)
    os.replace(tmp, out / "metrics.json")
    return metrics


FAILURE_STAGES = ("no contact", "touched, not lifted", "lifted, not in receptacle", "in receptacle, not done")


def failure_stage(milestones: Mapping[str, Any]) -> str:
    """The furthest stage a failed episode reached (:data:`FAILURE_STAGES`), from its env's milestones (first
    steps, None = never): the hand never touched the object; touched it but never lifted it; lifted it but never
    had it in the receptacle; had it in the receptacle but did not finish (still held, left again, the lid open)."""
    if milestones.get("touched") is None:
        return FAILURE_STAGES[0]
    if milestones.get("lifted") is None and milestones.get("in_receptacle") is None:
        return FAILURE_STAGES[1]
    if milestones.get("in_receptacle") is None:
        return FAILURE_STAGES[2]
    return FAILURE_STAGES[3]


def failure_modes(records: Sequence[Mapping[str, Any]], tasks: Sequence[str]) -> list[dict[str, Any]]:
    """Per task: the failed episodes by :func:`failure_stage`, how many tipped the object over at some step, the
    episodes that raised (``errors``) and failures without milestones (``unknown``: an env that records none).
    First record per (task, episode) wins, as in :func:`summarize`."""
    out = []
    for t, rs in _records_by_task(records, tasks).items():
        row: dict[str, Any] = {"task": t, "n": len(rs), "failures": sum(not r["success"] for r in rs),
                               **{stage: 0 for stage in FAILURE_STAGES}, "tipped": 0, "errors": 0, "unknown": 0}
        for r in rs:
            if r["success"]:
                continue
            ms = r.get("milestones")
            if r.get("error") is not None:
                row["errors"] += 1
            elif not ms:
                row["unknown"] += 1
            else:
                row[failure_stage(ms)] += 1
                row["tipped"] += ms.get("tipped") is not None
        out.append(row)
    return out


def write_failure_modes(rows: Sequence[Mapping[str, Any]], out_dir: str | Path) -> None:
    """``failures.md`` and ``failures.csv``: :func:`failure_modes` per task, and the sum."""
    out = Path(out_dir)
    cols = ["n", "failures", *FAILURE_STAGES, "tipped", "errors", "unknown"]
    with (out / "failures.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["task", *cols])
        for r in rows:
            w.writerow([r["task"], *(r[c] for c in cols)])
    total = {c: sum(int(r[c]) for r in rows) for c in cols}
    lines = ["# How far the failed episodes got", "",
             "The furthest stage each failed episode reached (the env's milestones: the hand touched the object, "
             "lifted it >= 3 cm, had it in the receptacle); `tipped`: failures in which the object was knocked "
             "over (> 45 degrees, outside the receptacle) at some step.", "",
             "| task | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for r in [*rows, {"task": "**all**", **total}]:
        name = r["task"] if r["task"].startswith("**") else short_name(r["task"])
        lines.append(f"| {name} | " + " | ".join(str(r[c]) for c in cols) + " |")
    (out / "failures.md").write_text("\n".join(lines) + "\n")


def _plot(summary: Sequence[TaskSummary], path: Path, mean: float) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg", force=True)
        from matplotlib.figure import Figure
    except ImportError as exc:
        log.warning("no plot written (%s): pip install matplotlib", exc)
        return
    names = [short_name(s.task) for s in summary]
    rates = [0.0 if s.n == 0 else s.rate for s in summary]
    err = [[r - s.low for r, s in zip(rates, summary)], [s.high - r for r, s in zip(rates, summary)]]
    fig = Figure(figsize=(max(4.0, 0.45 * len(summary) + 2), 4.2), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(summary))
    ax.bar(x, rates, yerr=err, capsize=3, color="tab:blue", label="success rate (Wilson 95%)")
    if not math.isnan(mean):
        ax.axhline(mean, color="tab:red", ls="--", lw=1, label=f"mean over tasks {mean:.3f}")
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    fig.suptitle(f"closed-loop success, n = {', '.join(sorted({str(s.n) for s in summary}))} per task", fontsize=9)
    ax.legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2, frameon=False)
    fig.savefig(path, dpi=110)
