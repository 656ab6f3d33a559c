"""The `stage2_sim` task: App. C's comparison for one stage-1 tokenizer — train stage 2 with it frozen, measure the
VLA offline, then in closed loop in the simulator — one row of ``experiment=app_c``'s table.

::

    fit (experiment=stage2, model/tokenizer=<method>) ──► checkpoint
        ──► cfg.offline (gala_exp.eval.vla_offline): denoised action error beside its baselines, bridge accuracy
        ──► cfg.evaluator (sim_mini) with the checkpoint as a policy (gala_exp.policies.vla, one copy per
            episode worker): success per task with Wilson intervals, videos
        ──► metrics.json: offline/<metric> + the simulator's success_rate, success_rate/<task>, ...

A re-run job whose run directory already holds an ok ``metrics.json`` computed from the same inputs
(``stage2_sim_inputs.json`` beside it: :func:`job_inputs`) returns it without training (:mod:`gala_exp.eval.resume`):
a killed or stopped ``experiment=app_c`` multirun, re-run with the same command, computes only the missing, failed
or stale jobs; ``rerun=true`` forces the work.

``fit_from=<checkpoint>`` skips the training of a job whose training was already run: the checkpoint of a
finished run of exactly this job's recipe (its ``.hydra/config.yaml``: the same resolved model, data, stage,
trainer and seed, the head's sampling keys aside — :func:`gala_exp.tasks.publish.finished_run`), saved at the
recipe's last step; the job then measures it offline and in closed loop as if it had trained it, and records the
run's code version beside its figures (``fit_code_version``). A run of any other recipe is refused, naming the
nodes that differ.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping
from typing import Any

import hydra
from omegaconf import DictConfig

from gala_exp.eval.evaluate import ModelSource
from gala_exp.models.factory import load_checkpoint
from gala_exp.tasks import fit as fit_task

log = logging.getLogger(__name__)

__all__ = ["INPUTS_FILE", "job_inputs", "run"]

#: Beside an App. C job's metrics.json: what it was computed from (:func:`job_inputs`).
INPUTS_FILE = "stage2_sim_inputs.json"
#: Config keys that change how fast a job runs or what it writes beside its figures, never the figures.
_NOT_INPUTS = {"evaluator": ("workers", "progress", "videos_per_task", "out_subdir"),
               "data": ("num_workers", "pin_memory", "persistent_workers", "prefetch_factor")}


def _zoo_names(node: Any) -> list[str]:
    """Every ``gala_exp.zoo.load`` entry a (resolved, plain) config node names, depth first."""
    out = []
    if isinstance(node, Mapping):
        if node.get("_target_") == "gala_exp.zoo.load" and node.get("name"):
            out.append(str(node["name"]))
        for v in node.values():
            out += _zoo_names(v)
    elif isinstance(node, (list, tuple)):
        for v in node:
            out += _zoo_names(v)
    return out


def job_inputs(cfg: DictConfig) -> dict[str, Any]:
    """What one App. C job's figures depend on: the digests of its resolved model, data, stage, trainer, offline
    and evaluator configs (without the keys that only change speed or side outputs), the seed, and the weights
    digest of every zoo entry the model loads (a stage-1 tokenizer republished under the same name is another
    input)."""
    from omegaconf import OmegaConf

    from gala_exp import zoo
    from gala_exp.eval.probe_cache import config_digest

    out: dict[str, Any] = {"seed": int(cfg.seed)}
    plain: dict[str, Any] = {}
    for key in ("model", "data", "stage", "trainer", "offline", "evaluator"):
        node = cfg.get(key)
        plain[key] = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else node
        out[key] = None if node is None else config_digest(plain[key], drop=_NOT_INPUTS.get(key, ()))
    out["zoo"] = {name: zoo.card(name).weights.sha256 for name in sorted(set(_zoo_names(plain["model"])))}
    return out


def _trained_run(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """({global_step, fit_from, fit_code_version}, checkpoint) of ``cfg.fit_from`` (module docstring), or a
    ValueError: a run of another recipe, an unfinished run, a checkpoint saved before the recipe's last step."""
    import torch

    from gala_exp.tasks.publish import finished_run

    _, ckpt, sha = finished_run(str(cfg.fit_from), cfg, key="fit_from", require_clean=False)
    # mapped, not read: only its step is wanted here (the weights are loaded where they are used)
    step = int(torch.load(ckpt, map_location="cpu", weights_only=False, mmap=True).get("global_step", -1))
    if step != int(cfg.trainer.max_steps):
        raise ValueError(f"fit_from: {ckpt} was saved at step {step}, the recipe trains {cfg.trainer.max_steps} "
                         "steps: name the run's last checkpoint")
    if sha is None or str(sha).endswith("-dirty"):
        log.warning("fit_from: %s was trained from %r, not a clean commit: its code is not exactly known", ckpt, sha)
    log.info("stage2_sim: reusing %s (step %d, code %s) instead of training", ckpt, step, sha)
    return {"global_step": step, "fit_from": str(ckpt), "fit_code_version": str(sha)}, str(ckpt)


def run(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """Train, evaluate offline, evaluate in closed loop (module docstring). Returns (metrics, checkpoint)."""
    if cfg.get("evaluator") is None or not getattr(hydra.utils.get_class(str(cfg.evaluator._target_)),
                                                   "needs_policy", False):
        raise ValueError("stage2_sim needs a simulation evaluator (evaluator=sim_mini)")
    from gala_exp.eval.resume import record_inputs, resumable

    inputs = job_inputs(cfg)
    done = None if cfg.get("rerun") else resumable(cfg.paths.output_dir, inputs, inputs_file=INPUTS_FILE,
                                                   what="stage2_sim", rerun_flag="rerun=true")
    if done is not None:
        return dict(done["metrics"]), str(done.get("checkpoint") or "")
    if cfg.get("fit_from"):
        metrics, ckpt = _trained_run(cfg)
    else:
        fit_metrics, ckpt = fit_task.fit(cfg)
        if not ckpt:
            raise ValueError("stage2_sim: fit saved no checkpoint; keep callbacks.model_checkpoint on")
        metrics = {"global_step": int(fit_metrics.get("global_step", 0))}
    if cfg.get("offline") is not None:
        model = load_checkpoint(ckpt, cfg.model)
        offline = hydra.utils.instantiate(cfg.offline)
        results = offline(model=model, cfg=cfg, source=ModelSource(ckpt_path=str(ckpt)))
        metrics.update({f"offline/{k}": float(v) for k, v in results.items()})
        del model
    from gala_exp.models.vla.action_head import head_sampling
    from gala_exp.policies.vla import VLAPolicy, vla_identity

    evaluator = hydra.utils.instantiate(cfg.evaluator, _convert_="all")
    # the job's sampling, whatever the checkpoint's run config says (a reused run may predate a sampling key)
    sampling = head_sampling(cfg.model.get("action_head"))
    policy = functools.partial(VLAPolicy, module=str(ckpt), seed=int(cfg.seed), **sampling)
    identity = vla_identity(ckpt, seed=int(cfg.seed), **sampling)
    metrics.update(evaluator(policy=policy, out_dir=cfg.paths.output_dir, identity=identity))
    record_inputs(cfg.paths.output_dir, inputs, INPUTS_FILE)
    return metrics, str(ckpt)
