"""A sweep job's resume rule, shared by the probe table's jobs and App. C's (``stage2_sim``): a re-run job returns
its earlier result only when that result finished (``metrics.json`` with status ok) and was computed from exactly
the same inputs — the digests it recorded beside it (``<kind>_inputs.json``) — so a killed or stopped multirun,
re-run with the same command, computes only the missing, failed or stale jobs (a zoo entry republished since, a
changed config)."""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

__all__ = ["completed_metrics", "record_inputs", "resumable"]


def completed_metrics(output_dir: str | Path) -> dict | None:
    """The record of ``<output_dir>/metrics.json`` if it exists with status ok, else None (unreadable -> None)."""
    path = Path(output_dir) / "metrics.json"
    if not path.exists():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        log.warning("%s is unreadable (%s): running the job again", path, exc)
        return None
    return record if record.get("status") == "ok" and isinstance(record.get("metrics"), dict) else None


#: the records :func:`resumable` handed back, by output directory, until :func:`take_reused` collects them: the
#: run wrapper (``gala_exp.tasks.main``) rewrites a reused job's metrics.json with the code version and the
#: seconds of the run that computed it, not of the one that found it done
_REUSED: dict[str, dict] = {}


def take_reused(output_dir: str | Path) -> dict | None:
    """The record :func:`resumable` returned for ``output_dir`` in this process (once), or None."""
    return _REUSED.pop(str(Path(output_dir).resolve()), None)


def resumable(output_dir: str | Path, inputs: Mapping[str, Any], *, inputs_file: str, what: str,
              rerun_flag: str) -> dict | None:
    """The finished record of ``output_dir`` if it was computed from exactly ``inputs`` (as recorded in
    ``inputs_file`` beside it), else None, with a log line saying why it is computed again (``what``: the job's
    kind, ``rerun_flag``: the override that forces the work)."""
    done = completed_metrics(output_dir)
    if done is None:
        return None
    path = Path(output_dir) / inputs_file
    try:
        stored = json.loads(path.read_text()) if path.exists() else None
    except (OSError, json.JSONDecodeError):
        stored = None
    if stored != json.loads(json.dumps(dict(inputs))):
        log.info("%s: %s holds a metrics.json of other or unrecorded inputs (weights, data or config, method or "
                 "seed changed since): computing it again", what, output_dir)
        return None
    log.info("%s: %s already holds an ok metrics.json of the same inputs: returning it (%s recomputes)", what,
             output_dir, rerun_flag)
    _REUSED[str(Path(output_dir).resolve())] = done
    return done


def record_inputs(output_dir: str | Path, inputs: Mapping[str, Any], inputs_file: str) -> Path:
    """Write the inputs a job is computed from beside its metrics.json (before its result: a job killed later has
    inputs but no ok result, and is computed again)."""
    path = Path(output_dir) / inputs_file
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(dict(inputs), indent=1, sort_keys=True))
    return path
