"""The Hydra tasks, one module each, and :func:`main`, which runs the configured one.

::

    python run.py ...  ──► main(cfg): seed ──► cfg.task (a `_partial_` node) ──► task(cfg) ──► metrics.json

    fit               gala_exp.tasks.fit               train with Lightning (stage 1), optionally test
    probe             gala_exp.tasks.probe             App. B's motion probe on a frozen stage-1 model
    eval              gala_exp.tasks.eval              measure a zoo entry or a checkpoint with cfg.evaluator
    publish           gala_exp.tasks.publish           fit + evaluate + write a zoo entry
    make_mini         gala_exp.tasks.make_mini         build the embedded mini corpus
    show_embodiments  gala_exp.tasks.show_embodiments  a picture of every embodiment's canonical cloud
    serve             gala_exp.tasks.serve             serve a policy over GR00T's protocol until `kill`

A task is a function ``(cfg, **its node's keys) -> metrics`` or ``-> (metrics, checkpoint)``; whatever it returns,
``metrics.json`` records it with the seed, the command-line overrides, the git commit and the checkpoint
(:mod:`gala_exp.tasks.runs`), on failure too. Tasks are the top layer: they import everything below them, and
nothing below imports a task.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import hydra
from omegaconf import DictConfig

from gala_exp.provenance import git_sha
from gala_exp.tasks.runs import write_metrics

log = logging.getLogger(__name__)

__all__ = ["main"]

#: the commit the first run of this process started from: a multirun's later jobs run the code the process
#: imported then, so a checkout that moved since is recorded as ``<that commit>-moved``, not as the new HEAD
_PROCESS_SHA: str | None = None


def _code_version() -> str | None:
    """The code this job runs: HEAD now for the process's first job; for a later one (a multirun's), the first
    job's commit, marked ``-moved`` if HEAD has changed since (the modules already imported are the old ones)."""
    global _PROCESS_SHA
    sha = git_sha()
    if _PROCESS_SHA is None:
        _PROCESS_SHA = sha
        return sha
    if sha != _PROCESS_SHA:
        log.warning("the checkout moved to %s since this process started from %s: recording %s-moved", sha,
                    _PROCESS_SHA, _PROCESS_SHA)
        return f"{_PROCESS_SHA}-moved"
    return sha


def main(cfg: DictConfig) -> dict:
    """Seed everything, run `cfg.task`, write metrics.json. Returns the metrics dict."""
    import pytorch_lightning as pl

    output_dir = Path(cfg.paths.output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    pl.seed_everything(int(cfg.seed), workers=True)
    if cfg.get("torch_threads"):
        import torch

        torch.set_num_threads(int(cfg.torch_threads))
    task = hydra.utils.instantiate(cfg.task)
    start = time.time()
    sha = _code_version()  # the code the run starts from: a checkout edited while it runs must not relabel it
    from gala_exp.eval.resume import take_reused

    try:
        result = task(cfg)
    except BaseException as exc:  # record the failure (sweeps list it as failed), then re-raise
        take_reused(output_dir)  # a record found done and then failed on is not this run's: never carried over
        write_metrics(output_dir, {}, cfg, status="failed", error=f"{type(exc).__name__}: {exc}",
                      seconds=time.time() - start, code_version=sha)
        raise
    metrics, checkpoint = (result or {}), None
    if isinstance(metrics, tuple):
        metrics, checkpoint = metrics
    reused = take_reused(output_dir)  # a finished job found done: its record keeps the run that computed it
    seconds, code_version = time.time() - start, sha
    if reused is not None:
        seconds, code_version = reused.get("seconds"), reused.get("git_sha")
        log.info("%s: reused (computed by code %s in %s s; found done by %s)", output_dir, code_version, seconds, sha)
    path = write_metrics(output_dir, metrics, cfg, checkpoint=checkpoint, seconds=seconds,
                         code_version=code_version)
    log.info("wrote %s", path)
    return metrics
