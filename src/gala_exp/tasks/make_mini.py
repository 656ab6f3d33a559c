"""The `make_mini` task (`python run.py experiment=make_mini`): build (or reuse) the embedded mini corpus."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from gala_exp.synth.mini.corpus import SOURCES, build_corpus, dir_bytes, is_complete, load_manifest

__all__ = ["make_mini_task"]


def make_mini_task(cfg=None, *, root: str, seed: int = 0, scale: str = "default", workers: int = 2,
                   force: bool = False, progress: bool = True) -> dict:
    """The `make_mini` task (`python run.py experiment=make_mini`): build (or reuse) the corpus, return its figures.

    Returns metrics: per source `<name>/{episodes, frames, tasks, MB, seconds, built}` — `seconds` is the source's
    recorded build time, `built` 1 if this run (re)built it — and `total/...` sums, plus `total/wall_seconds` of this
    run. `cfg` (the composed config, passed by `gala_exp.tasks.main`) is not needed.
    """
    t0 = time.time()
    root = Path(root)
    complete = is_complete(root, seed, scale)  # an unknown scale fails here
    if force or not complete:
        manifest = build_corpus(root, seed=seed, scale=scale, workers=workers, progress=progress, force=force)
        built = set(manifest.get("built_sources", []))
    else:
        manifest, built = load_manifest(root), set()
    metrics: dict[str, Any] = {}
    for name in SOURCES:
        s = manifest["sources"][name]
        metrics[f"{name}/episodes"] = s["episodes"]
        metrics[f"{name}/frames"] = s["frames"]
        metrics[f"{name}/tasks"] = s["tasks"]
        metrics[f"{name}/MB"] = round(dir_bytes(root / name) / 2**20, 2)
        metrics[f"{name}/seconds"] = s["seconds"]
        metrics[f"{name}/built"] = int(name in built)
    for k in ("episodes", "frames", "tasks", "MB", "seconds", "built"):
        metrics[f"total/{k}"] = round(sum(metrics[f"{n}/{k}"] for n in SOURCES), 2)
    metrics["total/MB"] = round(dir_bytes(root) / 2**20, 2)  # with the manifest and the contact sheet
    metrics["total/wall_seconds"] = round(time.time() - t0, 2)
    return metrics
