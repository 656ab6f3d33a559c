"""A release -> what the DataModule reads: discover its episodes, convert the ones not yet converted on the engine,
then assemble the LeRobot v3.0 dataset (and the hand sidecar) from the work folders, and write the manifest.

    summary = prepare(converter, release_root, dataset_root, work_root, engine="ray", workers=2)

* **Resumable**: a unit whose work folder holds a result of its digest is reused (units.py); a killed run re-run
  with the same command converts only the rest. Assembly is cheap (files are copied and remuxed, never re-encoded)
  and is redone whenever the set of finished units changed; the dataset is written beside its place and swapped in,
  so a crash never leaves half a dataset where the DataModule looks.
* **Errors**: a unit that fails is listed in the manifest with its error and the file at fault, and left out of the
  dataset; the others go on. Annotation files a converter could not read (a hand in one frame) are listed too.
* **Manifest** (``<work_root>/manifest.json``, and a copy in the dataset's ``meta/prepare_manifest.json``): the
  source, settings, engine, every unit (status, frames, seconds, checks, error), totals and throughput.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np

from gala_exp.lerobot.format import INFO_PATH
from gala_exp.lerobot.hands import HandSidecarWriter
from gala_exp.lerobot.writer import LeRobotWriter
from gala_exp.prepare.engine import run_units
from gala_exp.prepare.units import UnitResult, load_result, load_videos, unit_digest, work_dir, write_json

__all__ = ["MANIFEST", "prepare"]

MANIFEST = "manifest.json"


def _same(x):
    return x


def prepare(converter, release_root, dataset_root, work_root, *, engine: str = "ray", workers: int = 2,
            address: str | None = None, num_gpus_per_worker: float = 0.0, limit: int | None = None,
            progress: bool = True) -> dict:
    """Convert `release_root` with `converter` into the LeRobot dataset `dataset_root` (module docstring)."""
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    release_root, dataset_root, work_root = Path(release_root), Path(dataset_root), Path(work_root)
    units = converter.discover(release_root)
    if limit is not None:
        units = units[: int(limit)]
    ids = [u.id for u in units]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{converter.name}: unit ids are not unique in {release_root}")
    settings = converter.settings()
    jobs, results = [], []
    for u in units:
        digest = unit_digest(u, converter.name, settings)
        folder = work_dir(work_root, digest)
        done = load_result(folder, digest)
        if done is not None:
            results.append(done)
        else:
            jobs.append({"unit": u.to_dict(), "digest": digest, "folder": str(folder)})
    reused = len(results)
    bar = tqdm(total=len(units), initial=reused, desc=f"converting {converter.name}", unit="episode",
               disable=not progress)
    t_convert = time.perf_counter()
    errors = sum(r.status != "ok" for r in results)
    arrivals = []  # (seconds since the conversion started, frames) per converted unit, as results come back
    for r in run_units(jobs, functools.partial(_same, converter), engine=engine, workers=workers, address=address,
                       num_gpus_per_worker=num_gpus_per_worker):
        results.append(UnitResult(**r))
        arrivals.append((time.perf_counter() - t_convert, results[-1].frames))
        errors += results[-1].status != "ok"
        bar.update(1)
        bar.set_postfix(errors=errors)
    bar.close()
    convert_s = time.perf_counter() - t_convert
    by_id = {r.unit: r for r in results}
    ordered = [by_id[i] for i in sorted(by_id)]
    ok = [r for r in ordered if r.status == "ok"]
    manifest = {
        "source": converter.name, "release": str(release_root), "dataset": str(dataset_root),
        "settings": settings, "engine": engine, "workers": workers, "address": address,
        "units": len(units), "converted": len(jobs), "reused": reused, "ok": len(ok),
        "errors": [{"unit": r.unit, "error": r.error, "bad_file": r.bad_file} for r in results if r.status != "ok"],
        "bad_files": [{"unit": r.unit, **b} for r in ok for b in r.checks.get("bad_files", [])],
        "frames": int(sum(r.frames for r in ok)),
        "convert_wall_s": convert_s,
        "convert_frames_per_s": (sum(by_id[j["unit"]["id"]].frames for j in jobs) / convert_s
                                 if jobs and convert_s > 0 else None),
        # the engine's start-up (workers made, the converter built in each) before the first result, and the rate
        # once every worker has delivered once (its own start-up behind it): the frames of the later results over
        # the time from the w-th result to the last
        "first_result_s": arrivals[0][0] if arrivals else None,
        "steady_frames_per_s": _steady_rate(arrivals, 1 if engine == "local" else workers),
        "episodes": [r.to_dict() for r in ordered],
    }
    digests = [r.digest for r in ok]
    old = _read_manifest(dataset_root)
    if ok and (old is None or old.get("assembled_digests") != digests or not (dataset_root / INFO_PATH).is_file()):
        _assemble(converter, ok, work_root, dataset_root)
    manifest["assembled_digests"] = digests
    manifest["wall_s"] = time.perf_counter() - t0
    write_json(work_root / MANIFEST, manifest)
    if ok:
        write_json(dataset_root / "meta" / "prepare_manifest.json", manifest)
    return manifest


def _steady_rate(arrivals: list[tuple[float, int]], workers: int) -> float | None:
    """Frames per second after the ``workers``-th result (each worker's first result carries its start-up): the
    frames of the results after it over the time from it to the last; None with too few results to tell."""
    w = max(1, int(workers))
    if len(arrivals) < w + 2 or arrivals[-1][0] <= arrivals[w - 1][0]:
        return None
    return sum(f for _, f in arrivals[w:]) / (arrivals[-1][0] - arrivals[w - 1][0])


def _read_manifest(dataset_root: Path) -> dict | None:
    try:
        return json.loads((dataset_root / "meta" / "prepare_manifest.json").read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _assemble(converter, ok: list[UnitResult], work_root: Path, dataset_root: Path) -> None:
    """Write the dataset from the finished units' work folders, beside its place, then swap it in."""
    if dataset_root.exists() and not (dataset_root / INFO_PATH).is_file() and any(dataset_root.iterdir()):
        raise FileExistsError(f"{dataset_root} exists and is not a LeRobot dataset: refusing to replace it")
    tmp = dataset_root.with_name(f".{dataset_root.name}.assembling")
    if tmp.exists():
        shutil.rmtree(tmp)
    hands = None
    modality = getattr(converter, "modality", lambda: None)()
    codec = getattr(converter, "writer_codec", None) or converter.video_codec
    with LeRobotWriter.create(tmp, fps=converter.fps, features=converter.features(), robot_type=None,
                              video_codec=codec, crf=converter.crf, gop=converter.gop, modality=modality,
                              total_episodes=len(ok), show_progress=False) as w:
        for r in ok:
            folder = work_dir(work_root, r.digest)
            frames = {}
            if "frames" in r.files:
                with np.load(folder / r.files["frames"]) as z:
                    frames = {k: z[k] for k in z.files}
            ep = w.add_episode(frames, load_videos(folder), task=r.task)
            if "hands" in r.files:
                if hands is None:
                    hands = HandSidecarWriter(tmp, converter.faces(), **converter.sidecar())
                with np.load(folder / r.files["hands"]) as z:
                    hands.write_episode(ep, z["vertices"], z["keypoints"], z["valid"])
    if dataset_root.exists():
        shutil.rmtree(dataset_root)
    dataset_root.parent.mkdir(parents=True, exist_ok=True)
    os.replace(tmp, dataset_root)

