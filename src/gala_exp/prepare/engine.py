"""Running the units: Ray Data (a local cluster by default, a cluster's address for many machines) or in-process.

Why Ray Data and not DataTrove (what LeRobot ports DROID with): the work here is one heavy, stateful step per
episode — decode a video, pose two MANO hands (or run a hand reconstructor on a GPU), encode — whose workers hold a
model once and stream results back; Ray Data's actor pools (`map` with a callable class, `concurrency`, `num_cpus` /
`num_gpus` per actor) are that, with the same code on one machine and on a cluster, and with a per-episode
progress stream to the driver. DataTrove's pipelines are shaped for text documents and file-level shards under
SLURM; a hand reconstructor on GPU actors beside CPU decoding is not its model.

Each unit runs in `UnitWorker`, which builds the converter once per actor (its MANO files, its reconstructor),
pins the actor to one thread (the engine's own processes share the cores), and writes the unit's work folder and
its result.json (units.py). Results come back as small JSON strings, in completion order.
"""

from __future__ import annotations

import json
import shutil
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

from gala_exp.contracts.rollout import one_thread_per_worker
from gala_exp.prepare.units import ConversionError, Unit, UnitResult, save_videos, write_result

__all__ = ["ENGINES", "UnitWorker", "run_units"]

ENGINES = ("ray", "local")


class UnitWorker:
    """Convert one unit per call: ``{"job": json}`` -> ``{"result": json}`` (a UnitResult). Never raises for a bad
    unit: its error, traceback tail and the file at fault go into the result."""

    def __init__(self, factory: Callable[[], object]):
        one_thread_per_worker()
        self.converter = factory()

    def __call__(self, row: dict) -> dict:
        job = json.loads(row["job"])
        unit, digest, folder = Unit.from_dict(job["unit"]), job["digest"], Path(job["folder"])
        if folder.exists():
            shutil.rmtree(folder)  # what a killed attempt left: never mixed into this one
        folder.mkdir(parents=True)
        t0 = time.perf_counter()
        try:
            out = self.converter.convert(unit, folder)
            result = UnitResult(unit.id, digest, "ok", task=out.get("task") or unit.task, frames=int(out["frames"]),
                                checks=dict(out["checks"]),
                                files=dict(out.get("files", {})))
            result.checks["bad_files"] = list(out.get("bad_files", []))
            result.files.update(save_videos(folder, out.get("videos", {})))
        except ConversionError as e:
            result = UnitResult(unit.id, digest, "error", task=unit.task, error=str(e), bad_file=e.bad_file)
        except Exception as e:  # a converter bug or an unforeseen file: recorded, the run goes on
            tail = traceback.format_exc(limit=3).strip().splitlines()[-3:]
            result = UnitResult(unit.id, digest, "error", task=unit.task,
                                error=f"{type(e).__name__}: {e} | " + " / ".join(tail))
        result.seconds = time.perf_counter() - t0
        write_result(folder, result)
        return {"result": json.dumps(result.to_dict(), default=str)}


def run_units(jobs: Sequence[dict], factory: Callable[[], object], *, engine: str = "ray", workers: int = 2,
              address: str | None = None, num_gpus_per_worker: float = 0.0) -> Iterator[dict]:
    """Run `jobs` ({"unit", "digest", "folder"}) and yield each result (a UnitResult dict) as it finishes.

    engine="ray": Ray Data over an actor pool of `workers` (one CPU each, `num_gpus_per_worker` GPUs each); on a
    local cluster started here with `workers` CPUs unless `address` names a running cluster ("auto" or
    "ray://host:10001"). engine="local": in this process, one unit after another (debugging, tiny runs)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    rows = [{"job": json.dumps(j, default=str)} for j in jobs]
    if not rows:
        return
    if engine == "local":
        worker = UnitWorker(factory)
        for row in rows:
            yield json.loads(worker(row)["result"])
        return

    import ray

    started = False
    if not ray.is_initialized():
        env = {"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}}
        if address:
            ray.init(address=address, runtime_env=env, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env, log_to_driver=False,
                     configure_logging=False)
        started = True
    try:
        ctx = ray.data.DataContext.get_current()
        ctx.enable_progress_bars = False  # the driver's own bar counts episodes
        ctx.execution_options.preserve_order = False
        ds = ray.data.from_items(rows, override_num_blocks=len(rows))
        ds = ds.map(UnitWorker, fn_constructor_kwargs={"factory": factory},
                    compute=ray.data.ActorPoolStrategy(size=workers), num_cpus=1,
                    num_gpus=num_gpus_per_worker or None)
        for row in ds.iter_rows():
            yield json.loads(row["result"])
    finally:
        if started:
            ray.shutdown()
