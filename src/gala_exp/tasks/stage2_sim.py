"""The `stage2_sim` task: App. C's comparison for one stage-1 tokenizer — train stage 2 with it frozen, measure the
VLA offline, then in closed loop in the simulator — one row of ``experiment=app_c``'s table.

::

    fit (experiment=stage2, model/tokenizer=<method>) ──► checkpoint
        ──► cfg.offline (gala_exp.eval.vla_offline): denoised action error beside its baselines, bridge accuracy
        ──► cfg.evaluator (sim_mini) with the checkpoint as a policy (gala_exp.policies.vla, one copy per
            episode worker): success per task with Wilson intervals, videos
        ──► metrics.json: offline/<metric> + the simulator's success_rate, success_rate/<task>, ...

Re-running the sweep skips nothing by itself; each job is a full train + evaluation (minutes on 2 cores).
"""

from __future__ import annotations

import functools
import logging
from typing import Any

import hydra
from omegaconf import DictConfig

from gala_exp.eval.evaluate import ModelSource
from gala_exp.models.factory import load_checkpoint
from gala_exp.tasks import fit as fit_task

log = logging.getLogger(__name__)

__all__ = ["run"]


def run(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """Train, evaluate offline, evaluate in closed loop (module docstring). Returns (metrics, checkpoint)."""
    if cfg.get("evaluator") is None or not getattr(hydra.utils.get_class(str(cfg.evaluator._target_)),
                                                   "needs_policy", False):
        raise ValueError("stage2_sim needs a simulation evaluator (evaluator=sim_mini)")
    fit_metrics, ckpt = fit_task.fit(cfg)
    if not ckpt:
        raise ValueError("stage2_sim: fit saved no checkpoint; keep callbacks.model_checkpoint on")
    metrics: dict[str, Any] = {"global_step": int(fit_metrics.get("global_step", 0))}
    if cfg.get("offline") is not None:
        model = load_checkpoint(ckpt, cfg.model)
        offline = hydra.utils.instantiate(cfg.offline)
        results = offline(model=model, cfg=cfg, source=ModelSource(ckpt_path=str(ckpt)))
        metrics.update({f"offline/{k}": float(v) for k, v in results.items()})
        del model
    from gala_exp.policies.vla import VLAPolicy, vla_identity

    evaluator = hydra.utils.instantiate(cfg.evaluator, _convert_="all")
    policy = functools.partial(VLAPolicy, module=str(ckpt), seed=int(cfg.seed))  # its run's config rebuilds it
    identity = vla_identity(ckpt, seed=int(cfg.seed))
    metrics.update(evaluator(policy=policy, out_dir=cfg.paths.output_dir, identity=identity))
    return metrics, str(ckpt)
