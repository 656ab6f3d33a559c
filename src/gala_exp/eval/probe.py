"""App. B's motion probe, end to end (docs/design.md §9): frozen stage-1 model -> cached embeddings -> probe -> test.

What the ``probe`` task (:mod:`gala_exp.tasks.probe`) and the ``motion_probe`` evaluator
(:class:`gala_exp.eval.evaluate.MotionProbeEvaluator`) both run: :func:`run_probe`.
``python run.py experiment=probe probe.method=metis probe.stage1_ckpt=logs/stage1/runs/<time>/checkpoints/last.ckpt``

1. If this run directory already holds a ``metrics.json`` with status ok computed from the same inputs (the probed
   models' weight digests, the data and probe configs, method and seed: ``probe_inputs.json`` beside it), return
   it: a re-run sweep resumes, only missing, failed or stale jobs (e.g. a zoo entry republished since) are
   computed again; ``probe.rerun=true`` forces the work.
2. Load the frozen stage-1 model of ``probe.method`` (:func:`stage1_sources`, then
   :func:`gala_exp.sources.load_stage1`): a Lightning checkpoint rebuilt from the config of the run that wrote
   it, or a zoo entry (``gala_exp.zoo.load``). OPFA also loads GALA w/o PC, whose visual latent it is paired with.
3. Build ``cfg.data`` with ``stage=probe`` (App. B's train/val/test proportions), no augmentation, and the fixed
   ``probe.embedding_seed`` for on-device draws, so the three probe seeds share one split and one embedding cache.
4. Embeddings of every split, computed once per (model, data config, split) and cached
   (:mod:`gala_exp.eval.probe_cache`). Rows without any valid target (human hands) are dropped and counted.
5. Train the probe ``probe.model`` builds (its ``_target_``: :class:`~gala_exp.models.probe.module.MotionProbeModule`,
   ``_partial_``: the streams, method and state width come from the embeddings) with Lightning (AdamW, <= 100
   epochs, early stopping on ``val/loss``, best checkpoint), balanced sampling, seed ``cfg.seed``; test the best
   checkpoint (:func:`fit_probe`, which the probe's negative controls also run, on synthetic embeddings: a latent
   that encodes the target must beat the state-only probe, a random one must not). The finger error is reported per
   unit (``finger_err_rad`` over revolute joints, ``gripper_err_opening``, ``finger_err_m``): each finger slot's
   unit comes from the registry's ``native_units`` of the sample's embodiment (:func:`finger_units`).

Returns ``(metrics, best checkpoint path)``; ``gala_exp.tasks.main`` writes them to ``metrics.json``.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from gala_exp.eval import resume
from gala_exp.eval.resume import completed_metrics
from gala_exp.models import methods
from gala_exp.sources import ZOO_PREFIX, load_stage1
from gala_exp.trainer import build_trainer, instantiate_nodes

log = logging.getLogger(__name__)

__all__ = ["INPUTS_FILE", "ZOO_PREFIX", "build_datamodule", "completed_metrics", "constant_baselines", "finger_units",
           "fit_probe", "resumable", "run_probe", "stage1_sources"]

#: Beside a probe job's metrics.json: the digests of what it was computed from (see :func:`resumable`).
INPUTS_FILE = "probe_inputs.json"
#: ``resume.resumable`` for probe jobs: ``resumable(output_dir, inputs)``
resumable = functools.partial(resume.resumable, inputs_file=INPUTS_FILE, what="probe", rerun_flag="probe.rerun=true")


# ---------------------------------------------------------------------------------------------------- stage 1
def stage1_sources(cfg: DictConfig) -> tuple[str, str | None]:
    """(source of the probed model, source of OPFA's visual partner or None); a source is a path or ``zoo:<name>``.

    The probed model: ``cfg.zoo`` (a zoo entry) if set, else ``probe.stage1_ckpt``, else
    ``probe.checkpoints[probe.method]``. The visual partner of a method without a visual latent (OPFA:
    ``gala_wo_pc``, :mod:`gala_exp.models.methods`): ``probe.visual_ckpt``, else ``probe.checkpoints.<partner>``.
    """
    pc = cfg.probe
    method = str(pc.method)
    if method not in methods.names():
        raise ValueError(f"probe.method must be one of {list(methods.names())}, got {method!r}")
    table = dict(pc.get("checkpoints") or {})
    if cfg.get("zoo"):
        primary = ZOO_PREFIX + str(cfg.zoo)
    elif pc.get("stage1_ckpt"):
        primary = str(pc.stage1_ckpt)
    elif table.get(method):
        primary = str(table[method])
    else:
        raise ValueError(f"no stage-1 model for probe.method={method!r}: set probe.stage1_ckpt=<Lightning ckpt>, "
                         f"probe.checkpoints.{method}=<ckpt or zoo:name>, or zoo=<entry>")
    partner = None
    visual_partner = methods.get(method).visual_partner
    if visual_partner is not None:
        partner = pc.get("visual_ckpt") or table.get(visual_partner)
        if not partner:
            raise ValueError(f"{method} has no visual latent; App. B pairs it with {visual_partner}'s: set "
                             f"probe.visual_ckpt (or probe.checkpoints.{visual_partner}) to that checkpoint or zoo:name")
        partner = str(partner)
    return primary, partner


# ---------------------------------------------------------------------------------------------------- helpers
def _device(name: str | None) -> torch.device:
    if name in (None, "auto"):
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def _drop_untargeted(cache: dict[str, Any], split: str) -> tuple[dict[str, Any], int]:
    """Rows with no valid target entry (human hands) supervise nothing and are scored nowhere: drop, count, log."""
    from gala_exp.models.probe.module import entry_mask

    t = cache["targets"]
    keep = entry_mask(t["motion_mask"], t["motion_dim_mask"]).any(1)
    dropped = int((~keep).sum())
    if dropped:
        log.info("probe %s: %d of %d rows have no valid target (e.g. human hands): not used", split, dropped,
                 keep.numel())
        cache = {**cache, "latents": {k: v[keep] for k, v in cache["latents"].items()},
                 "ids": {k: v[keep] for k, v in cache["ids"].items()},
                 "targets": {k: v[keep] for k, v in t.items()}}
    if not bool(keep.any()):
        raise ValueError(f"probe {split} split: no sample has a valid motion target (App. B needs a full-pose or "
                         "native-annotated source)")
    return cache, dropped


def finger_units(vocabulary) -> list[list[str | None]]:
    """Per embodiment id (position in the data's ``embodiments`` vocabulary), the unit of each finger slot of its
    targets: ``gala_exp.data.motion.finger_slot_units`` of the registry's ``native_units`` (rad | m | opening); a
    human hand's are those of the target its true poses give (``motion.HUMAN_FINGER_UNITS``, where a source has
    them: ``motion_truth``)."""
    from gala_exp import embodiments
    from gala_exp.data.motion import HUMAN_FINGER_UNITS, finger_slot_units

    embs = [embodiments.get(str(name)) for name in vocabulary]
    return [list(HUMAN_FINGER_UNITS) if e.kind == "human" else list(finger_slot_units(e.native_units, len(e.sides)))
            for e in embs]


def constant_baselines(train: Mapping[str, torch.Tensor], test: Mapping[str, torch.Tensor],
                       embodiment: torch.Tensor, vocabulary=None) -> dict[str, float]:
    """The test errors of two predictors that read nothing, beside every probe's (a *reading*: App. B reports
    none): ``baseline_mean_<metric>``, the training targets' mean per dimension (over its valid entries), and
    ``baseline_zero_<metric>``, no motion at all. A latent carries a block's motion only where its probe beats
    both. ``train`` / ``test``: the splits' targets (``motion_target``, ``motion_dim_mask``); ``embodiment``: the
    test rows' ids, whose :func:`finger_units` give each finger entry's unit (the data's ``vocabulary``)."""
    from gala_exp import embodiments
    from gala_exp.models.probe.module import (FINGER_METRICS, FINGER_UNITS, entry_mask, finger_unit_codes,
                                              motion_error_sums)

    y, m = train["motion_target"].double(), entry_mask(train["motion_mask"], train["motion_dim_mask"])
    mean = torch.where(m, y, 0.0).sum(0) / m.sum(0).clamp(min=1)
    target, mask = test["motion_target"].double(), entry_mask(test["motion_mask"], test["motion_dim_mask"])
    codes = finger_unit_codes(finger_units(list(vocabulary) if vocabulary else embodiments.vocabulary()))
    units = codes[torch.as_tensor(embodiment).long()]
    out: dict[str, float] = {}
    for name, pred in (("mean", mean.expand_as(target)), ("zero", torch.zeros_like(target))):
        sums = motion_error_sums(pred, target, mask, units)
        if float(sums["pos_n"]) > 0:
            out[f"baseline_{name}_pos_err_m"] = float(sums["pos_sum"] / sums["pos_n"])
        if float(sums["rot_n"]) > 0:
            out[f"baseline_{name}_rot_err_deg"] = float(sums["rot_sum"] / sums["rot_n"])
        for unit in FINGER_UNITS:
            if float(sums[f"finger_n_{unit}"]) > 0:
                out[f"baseline_{name}_{FINGER_METRICS[unit]}"] = float(sums[f"finger_sum_{unit}"] /
                                                                       sums[f"finger_n_{unit}"])
    return out


def _data_overrides(cfg: DictConfig, model: torch.nn.Module | None) -> dict[str, Any]:
    """What the probe changes in ``cfg.data``: stage probe, no augmentation, the fixed on-device seed, and what the
    loaded stage-1 ``model`` reads (``models.factory.data_overrides_for``: METIS's start-frame keypoints). One
    place for both the datamodule and the data digest the embedding cache is keyed by."""
    from gala_exp.models.factory import data_overrides_for

    overrides: dict[str, Any] = {"stage": "probe", "augment": None}
    if model is not None:
        overrides.update(data_overrides_for(model, cfg.data))
    if cfg.probe.get("embedding_seed") is not None and "seed" in cfg.data:
        overrides["seed"] = int(cfg.probe.embedding_seed)
    return overrides


def build_datamodule(cfg: DictConfig, model: torch.nn.Module | None = None):
    """``cfg.data`` as the probe's datamodule, with :func:`_data_overrides`."""
    return hydra.utils.instantiate(cfg.data, **_data_overrides(cfg, model))


# ---------------------------------------------------------------------------------------------------- the probe
def run_probe(cfg: DictConfig) -> tuple[dict[str, Any], str | None]:
    """Train and test App. B's motion probe for ``cfg.probe.method`` (module docstring). -> (metrics, checkpoint)."""
    from gala_exp.eval.probe_cache import (
        CachedEmbeddings,
        assemble_streams,
        config_digest,
        extract_split,
        model_digest,
    )
    from gala_exp.models.probe.module import streams_for

    pc = cfg.probe
    output_dir = Path(cfg.paths.output_dir)
    method = str(pc.method)
    primary_src, partner_src = stage1_sources(cfg)
    entry = methods.get(method)
    encoder = load_stage1(primary_src, config=pc.get("stage1_config"), expect_geometry=entry.geometry)
    partner = (load_stage1(partner_src, config=pc.get("visual_config"),
                           expect_geometry=methods.get(entry.visual_partner).geometry) if partner_src else None)

    data_node = {**OmegaConf.to_container(cfg.data, resolve=True), **_data_overrides(cfg, encoder)}
    data_hash = config_digest(data_node)
    hashes = {"primary": model_digest(encoder), "partner": model_digest(partner) if partner is not None else None}
    probe_node = {k: v for k, v in OmegaConf.to_container(pc, resolve=True).items() if k not in ("rerun", "cache")}
    inputs = {"method": method, **hashes, "data": data_hash, "probe": config_digest(probe_node, drop=()),
              "seed": int(cfg.seed)}
    done = None if pc.get("rerun", False) else resumable(output_dir, inputs)
    if done is not None:
        return done["metrics"], done.get("checkpoint")
    resume.record_inputs(output_dir, inputs, INPUTS_FILE)

    datamodule = build_datamodule(cfg, encoder)  # opened only if some split is not cached yet
    device = _device(pc.get("device", "auto"))
    dtype = getattr(torch, str(pc.cache.get("dtype", "float32")))
    cache_kw = dict(cache_dir=pc.cache.dir, data_hash=data_hash, device=device, dtype=dtype,
                    refresh=bool(pc.cache.get("refresh", False)))

    datasets, dropped = {}, {}
    for split in ("train", "val", "test"):
        cache = extract_split(encoder, datamodule, split, model_hash=hashes["primary"], **cache_kw)
        visual = (extract_split(partner, datamodule, split, model_hash=hashes["partner"], **cache_kw)
                  if partner is not None else None)
        streams = assemble_streams(method, cache, visual)  # OPFA: matched by id before any row is dropped
        cache = {**cache, "latents": streams}
        cache, dropped[split] = _drop_untargeted(cache, split)
        datasets[split] = CachedEmbeddings(cache["latents"], cache)
    del encoder, partner  # the probe never needs them again (free the device for training)

    shapes = datasets["train"].stream_shapes()
    if list(shapes) != list(streams_for(method)):
        raise RuntimeError(f"method {method!r}: assembled streams {list(shapes)} != {list(streams_for(method))}")
    metrics, best = fit_probe(cfg, datasets, method=method, vocabulary=data_node.get("embodiments"))
    metrics["n_dropped_no_target"] = int(sum(dropped.values()))
    metrics.update(constant_baselines(datasets["train"].targets, datasets["test"].targets,
                                      datasets["test"].ids["embodiment"], data_node.get("embodiments")))
    log.info("probe %s seed %s: %s", method, cfg.seed, metrics)
    return metrics, best


def fit_probe(cfg: DictConfig, datasets: Mapping[str, Any], *, method: str | None,
              vocabulary=None) -> tuple[dict[str, Any], str | None]:
    """Step 5 of the module docstring on ready datasets: build the probe ``cfg.probe.model`` describes for the train
    split's streams, train it (App. B's protocol: AdamW, balanced sampling, early stopping on ``val/loss``, best
    checkpoint under ``cfg.paths.output_dir``), test the best checkpoint. -> (metrics, best checkpoint path).

    Args:
        cfg: the run config (``probe``, ``trainer``, ``logger``, ``seed``, ``paths``).
        datasets: ``{"train" | "val" | "test": CachedEmbeddings}``; their stream names and shapes become the probe's
            branches (none: the state-only probe).
        method: recorded in the module's hyper-parameters (None for a probe of no method's streams).
        vocabulary: the embodiment names the rows' ``embodiment`` ids index (default: the registry's vocabulary),
            whose ``native_units`` give each finger slot's unit.
    """
    import pytorch_lightning as pl

    from gala_exp import embodiments
    from gala_exp.data.motion import MOTION_DIM
    from gala_exp.eval.probe_cache import BalancedRowSampler

    pc = cfg.probe
    shapes = datasets["train"].stream_shapes()
    state_width = int(datasets["train"].targets["state"].shape[1])
    state_dim = pc.model.get("state_dim")
    if state_dim is None:
        state_dim = state_width
    elif int(state_dim) != state_width:
        raise ValueError(f"probe.model.state_dim={state_dim} (App. B: the 21-d state) but the data's state is "
                         f"{state_width}-d: set data.state_dim={state_dim} for a {state_dim}-d probe set, or "
                         "probe.model.state_dim=null to take the data's width")
    if int(datasets["train"].targets["motion_target"].shape[1]) != MOTION_DIM:
        raise ValueError(f"motion_target must be {MOTION_DIM}-d")

    # Re-seed: encoding (data loaders, model rebuilds) consumes the global RNG, and whether the embeddings came from
    # the cache must not change the probe's initialisation or dropout.
    pl.seed_everything(int(cfg.seed), workers=True)
    vocabulary = list(vocabulary) if vocabulary else list(embodiments.vocabulary())  # the ids the rows carry
    module = hydra.utils.instantiate(pc.model)(shapes, method=method, state_dim=int(state_dim),
                                               finger_units=finger_units(vocabulary),
                                               **OmegaConf.to_container(pc.optim, resolve=True))
    t = datasets["train"].targets
    module.fit_normalizer(t["motion_target"], t["motion_mask"], t["motion_dim_mask"])

    ids = datasets["train"].ids
    sampler = BalancedRowSampler(ids["dataset"], ids["task"], ids["episode"], seed=int(cfg.seed))
    batch = int(pc.batch_size)
    loaders = {"train": datasets["train"].loader(batch, sampler), "val": datasets["val"].loader(batch),
               "test": datasets["test"].loader(batch)}

    callbacks = instantiate_nodes(pc.get("callbacks"))
    ckpt_cb = next((c for c in callbacks if isinstance(c, pl.callbacks.ModelCheckpoint)), None)
    if ckpt_cb is None or ckpt_cb.monitor != "val/loss":
        raise ValueError("probe.callbacks needs a ModelCheckpoint monitoring val/loss (App. B: best checkpoint)")
    loggers = instantiate_nodes(cfg.get("logger"))
    # The probe is an MLP over cached rows: one device, whatever the trainer group says about data parallelism.
    # Validation every epoch: early-stopping patience counts epochs (App. B).
    trainer_kw = dict(max_epochs=int(pc.max_epochs), max_steps=-1, devices=1, num_nodes=1, strategy="auto",
                      check_val_every_n_epoch=1, val_check_interval=1.0, enable_checkpointing=True)
    trainer_kw.update(OmegaConf.to_container(pc.trainer, resolve=True) if pc.get("trainer") else {})
    trainer = build_trainer(cfg.trainer, callbacks=callbacks, loggers=loggers, **trainer_kw)
    for lg in loggers:
        lg.log_hyperparams({"probe": OmegaConf.to_container(pc, resolve=True), "seed": int(cfg.seed)})
    trainer.fit(module, train_dataloaders=loaders["train"], val_dataloaders=loaders["val"])
    best = ckpt_cb.best_model_path or None
    trainer.test(module, dataloaders=loaders["test"], ckpt_path="best" if best else None, verbose=False)

    best_score = ckpt_cb.best_model_score
    metrics = {
        **module.test_results,
        "best_val_loss": float(best_score) if best_score is not None else float("nan"),
        "epochs": int(trainer.current_epoch),
        "n_train": len(datasets["train"]), "n_val": len(datasets["val"]),
    }
    return metrics, best
