"""The `prepare` task (`python run.py experiment=prepare source=hoi4d`): a raw release of Table VIII -> the LeRobot
v3.0 dataset (+ hand sidecar) the DataModule reads, converted on the data engine, resumable, with a manifest
(:mod:`gala_exp.prepare.pipeline`)."""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from omegaconf import DictConfig

from gala_exp.prepare.pipeline import prepare

log = logging.getLogger(__name__)

__all__ = ["prepare_task"]


def prepare_task(cfg: DictConfig, *, engine: str = "ray", workers: int = 2, address: str | None = None,
                 num_gpus_per_worker: float = 0.0, limit: int | None = None, progress: bool = True) -> dict:
    """Convert ``cfg.source.release`` with ``cfg.source.converter`` into ``cfg.source.output`` (work folders and the
    manifest under ``cfg.source.work``). Returns the totals; the per-episode record is the manifest."""
    src = cfg.get("source")
    if src is None:
        raise ValueError("experiment=prepare needs a release: source=<hoi4d> (conf/source/)")
    release = Path(str(src.release)).expanduser()
    if not release.exists():
        raise FileNotFoundError(f"source {src.name!r}: the release is not at {release}. Download it yourself (it "
                                f"cannot be fetched here) and set source.release=<folder> (or {src.env_var})")
    converter = hydra.utils.instantiate(src.converter)
    m = prepare(converter, release, src.output, src.work, engine=engine, workers=int(workers), address=address,
                num_gpus_per_worker=float(num_gpus_per_worker), limit=limit, progress=progress)
    for e in m["errors"]:
        log.error("%s: %s%s", e["unit"], e["error"], f" (file: {e['bad_file']})" if e["bad_file"] else "")
    for b in m["bad_files"]:
        log.warning("%s: %s: %s", b["unit"], b["file"], b["error"])
    msg = (f"{src.name}: {m['ok']}/{m['units']} episodes, {m['frames']} frames -> {src.output} "
           f"({m['converted']} converted, {m['reused']} reused, {len(m['errors'])} failed; manifest "
           f"{Path(src.work) / 'manifest.json'})")
    log.info(msg)
    print(msg)
    return {k: m[k] for k in ("units", "ok", "converted", "reused", "frames", "wall_s", "convert_wall_s",
                              "convert_frames_per_s")} | {"errors": len(m["errors"]), "bad_files": len(m["bad_files"])}
