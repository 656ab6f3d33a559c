"""The embedded mini corpus: four small mixed-embodiment LeRobot datasets the project renders itself. This module
orchestrates it (budgets, seeds, scheduling over worker processes, the lock, the manifest); each source's episode
script is its module in `sources/`.

::

    root/
      human/      LeRobot v3.0: ego_view video + task only (no state/action, as human data is), and the hand
                  sidecar (hands/: per frame and hand a capsule-hand mesh, 21 OpenPose keypoints, valid; camera
                  frame, OpenCV axes), written as a reconstructor would; meta/procedural_hand_pose.npz keeps the
                  generating pose, ground truth a reconstructor would not have: "episode_{i:06d}/joints" (T, 2, 20)
                  float32 (procedural_hand.JOINT_NAMES; axis 1 = left, right) and ".../wrist_pose" (T, 2, 7) world
                  xyz + wxyz quaternion
      robotiq/    LeRobot v3.0, DROID-like: Panda arm + Robotiq 2F-85, state/action 8-d float32 (7 arm joints +
                  gripper position in [0, 1]), exterior_1_left + wrist_left cameras, 15 fps
      gr1/        LeRobot v2.0 GR00T-style: GR1 arms + Fourier hands, 44-d float64 state/action in the
                  RoboCasa-GR1 layout (meta/modality.json), ego_view, annotation.human.* columns, 20 fps
      inspire/    LeRobot v3.0: Inspire right hand on a free wrist, the full-pose probe embodiment: 21-d float32
                  state/action = wrist position (3) + 6-d rotation (R[:, 0], R[:, 1]) + 12 finger joints, front
                  camera, 20 fps
      corpus.json         the manifest: seed, scale, code version, per-source figures; written last, atomically
      contact_sheet.png   a few labelled frames per source

Every frame is rendered by MuJoCo (offscreen, EGL or OSMesa) from robosuite's own models and the procedural hand
(`scenes.py`), posed from the very values the dataset stores: the state is cast to its stored dtype first, coupled
joints (Robotiq gripper position -> 6 joints, Fourier 6 actuated -> 11 joints) go through the embodiment registry's
`state_to_joints`, and the Inspire wrist is placed from the stored 6-d rotation after Gram-Schmidt, so vision and
the point clouds the training code computes from the state agree. Motions are minimum-jerk keyframe trajectories
(`motions.py`) of wrist/arm and fingers, one task per episode, deterministic per (seed, source, episode).

Completeness. A source is built in `root/.building-<name>-<pid>/` and renamed to `root/<name>/` only when its
writer, sidecar and `meta/mini_source.json` (the source's marker) are complete; `corpus.json` is written after all
sources. `ensure_corpus` reuses a corpus whose manifest matches (seed, scale, code version, spec hash) and whose
source markers match; otherwise it (re)builds exactly the sources whose markers are missing or stale, then writes
the manifest. A crash at any point leaves no half-written folder under a final name.

*Readings* (the appendix is silent): the probe split of `inspire` follows App. B's proportions over (t, t+k) pairs
with k = round(0.8 s * fps) (`gala_exp.data.splits.probe_split`); "every joint swept over most of its range" is
checked for the joints the geometry uses (end-effector joints and the human hand's 20 joints), over the range the
stored state can reach through `state_to_joints` (a Robotiq inner finger only ever spans [-0.8, 0] of its
[-0.8757, 0.8757] limits; arm joints move within a visible workspace, not over their full limits).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from gala_exp.synth.mini.contact_sheet import contact_sheet
from gala_exp.synth.mini.gl import select_gl_backend
from gala_exp.synth.mini.sources import SOURCE_CLASSES
from gala_exp.synth.mini.sources.base import SourceBudget

log = logging.getLogger(__name__)

__all__ = [
    "CORPUS_VERSION",
    "FPS",
    "HUMAN_POSE_FILE",
    "MANIFEST",
    "SCALES",
    "SOURCES",
    "SOURCE_MARKER",
    "build_corpus",
    "dir_bytes",
    "ensure_corpus",
    "is_complete",
    "load_manifest",
    "manifest_mismatch",
]

#: Bump when the generated content changes: a corpus built by another version is rebuilt.
CORPUS_VERSION = "1"
MANIFEST = "corpus.json"
SOURCE_MARKER = "meta/mini_source.json"
HUMAN_POSE_FILE = "meta/procedural_hand_pose.npz"
#: Source order; also each source's id in the per-episode seeds.
SOURCES: tuple[str, ...] = ("human", "robotiq", "gr1", "inspire")
#: Frames per second of each source (the source class's `fps`).
FPS: dict[str, float] = {n: SOURCE_CLASSES[n].fps for n in SOURCES}

#: Corpus sizes. "default" meets the budgets (>= 32 episodes and >= 4 tasks per source, >= 400 probe test pairs
#: for inspire, <= 100 MB, <= 6 min on 2 cores; measured: 13.9k frames, 31 MB, ~100 s on 2 busy cores); "tiny"
#: (4 episodes of 20-26 frames per source, 96x96) is for fast tests.
SCALES: dict[str, dict[str, SourceBudget]] = {
    "default": {
        "human": SourceBudget(36, (48, 64)),
        "robotiq": SourceBudget(40, (48, 60)),
        "gr1": SourceBudget(40, (56, 72)),
        "inspire": SourceBudget(72, (64, 80)),
    },
    # >= 4 episodes per source: a probe split needs 3 (train/val/test) and stage 1 keeps 2 for validation.
    "tiny": {name: SourceBudget(4, (20, 26), (96, 96)) for name in SOURCES},
}


def _spec_hash(name: str, spec: SourceBudget, seed: int) -> str:
    text = json.dumps({"version": CORPUS_VERSION, "source": name, "spec": asdict(spec), "seed": int(seed)},
                      sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _rng(seed: int, name: str, episode: int) -> np.random.Generator:
    """The generator of one episode: a function of (seed, source, episode) only, so workers can't perturb it."""
    return np.random.default_rng([int(seed), SOURCES.index(name), int(episode)])


def dir_bytes(path: Path) -> int:
    """Bytes of every file under `path`."""
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _task_order(seed: int, name: str, n_episodes: int, n_tasks: int) -> np.ndarray:
    """Balanced task ids: each block of n_tasks episodes holds every task once, in a seeded order."""
    rng = np.random.default_rng([int(seed), SOURCES.index(name), 1_000_003])
    blocks = [rng.permutation(n_tasks) for _ in range((n_episodes + n_tasks - 1) // n_tasks)]
    return np.concatenate(blocks)[:n_episodes]


def _build_source(name: str, root: str, seed: int, scale: str, progress: bool, position: int = 0) -> dict:
    """Render and write one source into `root/<name>` (via a temporary folder). Returns its figures."""
    from tqdm.auto import tqdm

    from gala_exp.lerobot import LeRobotWriter

    start = time.time()
    spec = SCALES[scale][name]
    root = Path(root)
    final = root / name
    tmp = root / f".building-{name}-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    src = SOURCE_CLASSES[name](spec)
    src.setup()
    tasks = src.tasks()
    order = _task_order(seed, name, spec.episodes, len(tasks))
    writer = LeRobotWriter.create(tmp, fps=src.fps, features=src.features(), robot_type=src.robot_type,
                                  version=src.version, show_progress=False, total_episodes=spec.episodes,
                                  **src.writer_kwargs())
    sidecar = src.sidecar_writer(tmp)
    poses: dict[str, np.ndarray] = {}
    frames = 0
    bar = tqdm(total=spec.episodes, desc=f"mini/{name}", unit="ep", position=position, leave=True,
               disable=not progress, dynamic_ncols=True)
    try:
        for ep in range(spec.episodes):
            rng = _rng(seed, name, ep)
            n = int(rng.integers(spec.frames[0], spec.frames[1] + 1))
            out = src.episode(rng, tasks[int(order[ep])], n)
            idx = writer.add_episode(out["frames"], out["videos"], task=out["task"],
                                     annotations=out.get("annotations"))
            if sidecar is not None:
                sidecar.write_episode(idx, *out["hands"])
                for k, v in out["pose"].items():
                    poses[f"episode_{idx:06d}/{k}"] = v
            frames += n
            bar.update(1)
        writer.finalize()
    except BaseException:
        writer.abort()
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        bar.close()
        src.close()
    if poses:
        np.savez_compressed(tmp / HUMAN_POSE_FILE, **poses)
    stats = {
        "source": name, "seed": int(seed), "scale": scale, "corpus_version": CORPUS_VERSION,
        "spec_hash": _spec_hash(name, spec, seed), "spec": asdict(spec), "fps": src.fps,
        "format": src.version, "episodes": spec.episodes, "frames": frames, "tasks": len(tasks),
        "task_names": [t.instruction for t in tasks],
    }
    stats["seconds"] = round(time.time() - start, 2)
    stats["bytes"] = dir_bytes(tmp)
    marker = tmp / SOURCE_MARKER
    marker.write_text(json.dumps(stats, indent=2) + "\n")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    return stats


@contextlib.contextmanager
def _one_cpu(slot: int | None):
    """Run on one CPU (of those allowed) with torch on one thread (None = leave both alone), restoring both afterwards.

    Parallel workers each get their own core, so llvmpipe's and libx264's thread pools (sized from the CPUs a
    process may use) do not fight over the same cores. Torch sizes its pool from the machine's cores instead, and
    two spinning threads on one CPU made the procedural hand's batched FK 60x slower (0.25 s a call instead of
    4 ms; half the human source's build), so a pinned worker runs it on one thread.
    """
    if slot is None:  # in-process: nothing to pin
        yield
        return
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    getter = getattr(os, "sched_getaffinity", None)  # not on every OS: then only the thread count
    allowed = sorted(getter(0)) if getter is not None else None
    if allowed is not None:
        os.sched_setaffinity(0, {allowed[slot % len(allowed)]})
    try:
        yield
    finally:
        if allowed is not None:
            os.sched_setaffinity(0, allowed)
        torch.set_num_threads(threads)


def _build_group(names: Sequence[str], root: str, seed: int, scale: str, progress: bool,
                 slot: int | None) -> list[dict]:
    """Worker entry point (top level so it pickles under spawn): build `names` one after another, on CPU `slot`."""
    logging.getLogger("robosuite").setLevel(logging.ERROR)
    with _one_cpu(slot):
        return [_build_source(n, root, seed, scale, progress, slot or 0) for n in names]


def load_manifest(root: str | os.PathLike) -> dict | None:
    """`root/corpus.json` as a dict, or None if it is missing or unreadable."""
    path = Path(root) / MANIFEST
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _source_ok(root: Path, name: str, spec: SourceBudget, seed: int) -> bool:
    """The source folder is complete (marker present, matching this spec and seed, dataset readable)."""
    try:
        marker = json.loads((root / name / SOURCE_MARKER).read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return (marker.get("spec_hash") == _spec_hash(name, spec, seed) and (root / name / "meta" / "info.json").is_file()
            and (name != "human" or (root / name / "hands" / "info.json").is_file()))


def manifest_mismatch(manifest: dict | None, seed: int, scale: str) -> str | None:
    """What makes an existing corpus manifest another corpus than (``seed``, ``scale``, this code version), as a
    phrase for the log; None when there is no manifest or it matches."""
    if not manifest:
        return None
    wanted = {"scale": scale, "seed": seed, "corpus_version": CORPUS_VERSION}
    diff = [f"{k} {manifest.get(k)!r} (wanted {v!r})" for k, v in wanted.items() if manifest.get(k) != v]
    return ", ".join(diff) or None


def _manifest_ok(manifest: dict | None, seed: int, scale: str) -> bool:
    return bool(manifest) and manifest_mismatch(manifest, seed, scale) is None \
        and set(manifest.get("sources", {})) == set(SOURCES)


#: Relative cost per frame (rendering, encoding, the human hand sidecar's meshes), measured building the default
#: corpus on 2 idle cores, one pinned worker each (llvmpipe, 128 px): inspire 5.5 ms, human 6.9 ms, gr1 12.5 ms,
#: robotiq 18.7 ms (two cameras). On 2 workers the schedule pairs robotiq + human and gr1 + inspire (~54 s / ~61 s).
_COST = {"inspire": 1.0, "robotiq": 3.4, "gr1": 2.3, "human": 1.25}


def is_complete(root: str | os.PathLike, seed: int, scale: str) -> bool:
    """The corpus at `root` is the one asked for and whole: a manifest for (seed, scale, this code version) and
    every source's marker matching. Unknown `scale` -> ValueError."""
    specs = _check_scale(scale)
    root = Path(root)
    return _manifest_ok(load_manifest(root), seed, scale) and all(_source_ok(root, n, specs[n], seed) for n in SOURCES)


def _costs(names: Sequence[str], specs: Mapping[str, SourceBudget]) -> dict[str, float]:
    """Each source's expected build cost: `_COST` per frame x its episodes x its mean frames (up to a factor 2)."""
    return {n: _COST[n] * specs[n].episodes * sum(specs[n].frames) for n in names}


def _schedule(names: Sequence[str], specs: Mapping[str, SourceBudget], workers: int) -> list[list[str]]:
    """Split sources into <= `workers` groups of similar total cost (longest first, to the lightest group)."""
    cost = _costs(names, specs)
    groups: list[list[str]] = [[] for _ in range(min(workers, len(names)))]
    load = [0.0] * len(groups)
    for n in sorted(names, key=lambda n: -cost[n]):
        i = int(np.argmin(load))
        groups[i].append(n)
        load[i] += cost[n]
    return [g for g in groups if g]


def _check_scale(scale: str) -> dict[str, SourceBudget]:
    if scale not in SCALES:
        raise ValueError(f"unknown mini corpus scale {scale!r}; choose one of {sorted(SCALES)}")
    return SCALES[scale]


@contextlib.contextmanager
def _locked(root: Path):
    """Hold an exclusive lock on `root/.lock` (several processes, e.g. DDP ranks, may ask for one corpus)."""
    import fcntl

    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build_corpus(root: str | os.PathLike, *, seed: int = 0, scale: str = "default", workers: int = 2,
                 progress: bool = True, sources: Sequence[str] | None = None, force: bool = False) -> dict:
    """Build the corpus's sources (those missing or stale, or all with `force`) and write the manifest.

    Args:
        root: corpus folder (created).
        seed: corpus seed: same seed -> identical arrays and frames.
        scale: "default" or "tiny" (`SCALES`).
        workers: processes that render in parallel, each on its own CPU, sources split between them by cost
            (0, or a single source to build: in this process).
        progress: tqdm bars per source.
        sources: restrict to these sources (default all).
        force: rebuild even complete sources.

    Returns:
        the manifest dict (also written to `root/corpus.json`): seed, scale, corpus_version, and per source its
        figures (episodes, frames, tasks, bytes, seconds, fps, format, spec).
    """
    specs = _check_scale(scale)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    seed = int(seed)
    names = list(SOURCES if sources is None else sources)
    unknown = [n for n in names if n not in SOURCES]
    if unknown:
        raise KeyError(f"unknown mini corpus sources {unknown}; sources: {list(SOURCES)}")
    root = Path(root)
    start = time.time()
    with _locked(root):
        (root / MANIFEST).unlink(missing_ok=True)  # from here on the corpus is incomplete until rewritten
        for stale in root.glob(".building-*"):  # left by a crashed build (we hold the lock: nobody is writing)
            shutil.rmtree(stale, ignore_errors=True)
        todo = [n for n in names if force or not _source_ok(root, n, specs[n], seed)]
        results: dict[str, dict] = {}
        if todo:
            select_gl_backend()
            groups = _schedule(todo, specs, max(1, int(workers)))
            if workers and workers > 0 and len(groups) > 1:
                import multiprocessing as mp
                from concurrent.futures import ProcessPoolExecutor

                # Fresh interpreters (spawn): MuJoCo/GL state is never forked. One group of sources per worker,
                # each worker on its own CPU.
                with ProcessPoolExecutor(len(groups), mp_context=mp.get_context("spawn")) as pool:
                    futures = [pool.submit(_build_group, g, str(root), seed, scale, progress, slot)
                               for slot, g in enumerate(groups)]
                    for fut in futures:
                        for stats in fut.result():
                            results[stats["source"]] = stats
            else:
                for stats in _build_group(todo, str(root), seed, scale, progress, None):
                    results[stats["source"]] = stats
        for n in SOURCES:
            if n not in results and _source_ok(root, n, specs[n], seed):
                results[n] = json.loads((root / n / SOURCE_MARKER).read_text())
        manifest = {
            "corpus_version": CORPUS_VERSION, "seed": seed, "scale": scale,
            "built_sources": todo, "seconds": round(time.time() - start, 2),
            "sources": {n: {**results[n], "path": n} for n in SOURCES if n in results},
        }
        if set(manifest["sources"]) == set(SOURCES):
            try:
                contact_sheet(root, root / "contact_sheet.png", SOURCES)
            except Exception as e:  # a picture must never cost the corpus; say so loudly
                log.warning("contact sheet failed: %s: %s", type(e).__name__, e)
            tmp = root / f".{MANIFEST}.tmp-{os.getpid()}"
            tmp.write_text(json.dumps(manifest, indent=2) + "\n")
            os.replace(tmp, root / MANIFEST)  # last: its presence marks a complete corpus
    return manifest


def ensure_corpus(root: str | os.PathLike, *, seed: int = 0, scale: str = "default", progress: bool = True,
                  workers: int = 2) -> dict[str, Path]:
    """Make whatever of the corpus is missing and return {source: dataset root}.

    A corpus with a manifest for this seed, scale and code version whose sources are all complete is reused as it
    is; anything else (no manifest, another seed/scale/version, a source missing or half-written) is completed by
    `build_corpus`, which rebuilds exactly the sources that are not complete.
    """
    root = Path(root)
    if not is_complete(root, seed, scale):
        manifest = load_manifest(root)
        other = manifest_mismatch(manifest, seed, scale)
        if other:  # a whole other corpus is about to be replaced: minutes of rendering, so say it loudly
            log.warning("mini corpus at %s was built with %s: REPLACING it (minutes of rendering). To use it as it "
                        "is, run with data.mini_scale=%s data.mini_seed=%s", root, other, manifest.get("scale"),
                        manifest.get("seed"))
        log.info("mini corpus at %s is missing or incomplete: building (seed=%s, scale=%s)", root, seed, scale)
        manifest = build_corpus(root, seed=seed, scale=scale, workers=workers, progress=progress)
        if set(manifest["sources"]) != set(SOURCES):
            raise RuntimeError(f"mini corpus at {root}: sources {sorted(set(SOURCES) - set(manifest['sources']))} "
                               "were not built")
    return {n: root / n for n in SOURCES}
