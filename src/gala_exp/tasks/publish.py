"""The `publish` task (``python run.py experiment=zoo_publish model=<arch>``): train, evaluate, publish to the zoo.

::

    fit (gala_exp.tasks.fit) ──► checkpoint ──► cfg.model + its weights, strict (gala_exp.models.factory)
        ──► cfg.evaluator (the recon evaluator) ──► gala_exp.zoo.publish ──► <zoo_dir>/<arch>.<tag>.{safetensors,yaml}

See ``zoo/README.md``. The zoo itself (``gala_exp.zoo``) is a store that imports no task; this is the one place
training, evaluation and the store meet.
"""

from __future__ import annotations

from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from gala_exp import zoo
from gala_exp.eval.evaluate import ModelSource, card_metrics, run_evaluator
from gala_exp.models.factory import load_checkpoint
from gala_exp.tasks import fit as fit_task
from gala_exp.tasks.runs import hydra_choices, overrides

__all__ = ["publish"]


def publish(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """Train stage 1, evaluate the result, publish it as a zoo entry (module docstring).

    1. ``gala_exp.tasks.fit.fit(cfg)`` trains stage 1 on ``cfg.data`` and returns its checkpoint;
    2. the model is rebuilt from ``cfg.model`` and the checkpoint's weights loaded strictly;
    3. ``cfg.evaluator`` (the recon evaluator) measures it (``gala_exp.eval.evaluate.run_evaluator``);
    4. :func:`gala_exp.zoo.publish` writes ``<publish.zoo_dir>/<arch>.<tag>.{safetensors,yaml}`` with those metrics.

    ``publish.arch`` defaults to the ``model`` group choice; the card's overrides are this job's command line
    without ``paths.*``, ``hydra.*`` and ``publish.zoo_dir`` (where files go does not change the entry).
    Returns (metrics, checkpoint path).
    """
    pc = cfg.publish
    choices, job_overrides = hydra_choices(), overrides()
    arch = pc.get("arch") or choices.get("model")
    if not arch:
        raise ValueError("publish.arch is not set and no Hydra `model` choice is known: pass publish.arch=<arch>")
    name = f"{arch}.{pc.tag}"
    dataset = pc.get("dataset") or choices.get("data")
    if not dataset:
        raise ValueError("publish.dataset is not set and no Hydra `data` choice is known: pass publish.dataset=<name>")
    job_overrides = [o for o in job_overrides
                     if not o.lstrip("+~").startswith(("paths.", "hydra.", "hydra/", "publish.zoo_dir="))]
    if not job_overrides:
        job_overrides = list(pc.get("overrides") or ["experiment=zoo_publish", f"model={arch}"])

    fit_metrics, ckpt = fit_task.fit(cfg)
    if not ckpt:
        raise ValueError("zoo_publish: fit saved no checkpoint to publish; keep callbacks.model_checkpoint on")
    model = load_checkpoint(ckpt, cfg.model)  # this run's own Lightning checkpoint, strictly

    evaluator = hydra.utils.instantiate(cfg.evaluator)
    results = run_evaluator(evaluator, model, cfg, ModelSource(ckpt_path=str(ckpt)))
    data_overrides = [o for o in job_overrides if o.startswith(("data=", "data.", "+data."))]
    c = zoo.publish(
        model, name=name, description=str(pc.description).format(arch=arch, tag=pc.tag), overrides=job_overrides,
        resolved_config=OmegaConf.to_container(cfg.model, resolve=True),
        data={"dataset": str(dataset), "seed": int(cfg.seed), "steps": int(fit_metrics.get("global_step", 0)),
              "overrides": data_overrides},
        metrics=card_metrics(results, evaluator, seeds=[int(cfg.seed)]),
        license=str(pc.license), zoo_dir=pc.get("zoo_dir"), paper=pc.get("paper"), notes=pc.get("notes"),
        url=pc.get("url"), hub_id=pc.get("hub_id"),
    )
    print(f"published {c.name}: {zoo.zoo_root(pc.get('zoo_dir')) / c.weights.file} ({c.weights.size} bytes, sha256 "
          f"{c.weights.sha256})")
    return {**results, "global_step": int(fit_metrics.get("global_step", 0))}, str(ckpt)
