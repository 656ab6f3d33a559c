"""The `publish` task (``python run.py experiment=zoo_publish model=<arch>``): train, evaluate, publish to the zoo.

::

    fit (gala_exp.tasks.fit) ──► checkpoint ──► cfg.model + its weights, strict (gala_exp.models.factory)
        ──► cfg.evaluator (the recon evaluator) ──► fingerprint (a few validation pairs + the outputs on them)
        ──► gala_exp.zoo.publish ──► <zoo_dir>/<arch>.<tag>.{safetensors,yaml,fingerprint.safetensors}

:func:`write_fingerprint` (``python -m gala_exp.tasks.publish fingerprint NAME``) rewrites an existing entry's
fingerprint and data contract from its card's own config, without retraining.

See ``zoo/README.md``. The zoo itself (``gala_exp.zoo``) is a store that imports no task; this is the one place
training, evaluation and the store meet.
"""

from __future__ import annotations

import builtins
import logging
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from gala_exp import zoo
from gala_exp.eval.evaluate import ModelSource, card_metrics, run_evaluator
from gala_exp.models.factory import load_checkpoint
from gala_exp.models.vla.action_head import head_sampling
from gala_exp.tasks import fit as fit_task
from gala_exp.tasks.runs import hydra_choices, overrides
from gala_exp.zoo.card import CONTRACT_KEYS, freeze, thaw
from gala_exp.zoo.store import file_sha256

log = logging.getLogger(__name__)

__all__ = ["FINGERPRINT_BATCHES", "closed_loop_metrics", "data_contract", "entry_config", "fingerprint_pool", "main",
           "publish", "stage2_record", "text_tokenizer_record", "write_fingerprint"]

#: Validation batches the fingerprint's samples are chosen from (gala_exp.zoo.fingerprint.make).
FINGERPRINT_BATCHES = 2
_FROM_CONFIG = ("image_size", "num_views", "num_points", "num_keypoints", "native_dim", "point_scale", "pair_frame",
                "axis_convention", "goal_offset_s")


def data_contract(data: Mapping[str, Any], *, corpus: str | None) -> dict[str, Any]:
    """The contract of the resolved data config ``data`` (``cfg.data``), ``corpus`` being its name (the ``data``
    group choice). The ``corpus_*`` fields are the generated mini corpus's (``gala_exp.synth.mini.corpus``:
    ``CORPUS_VERSION``, ``data.mini_seed``, ``data.mini_scale``) when the config builds it
    (``build_if_missing``), else None: a real dataset has no generator version or seed. ``frames`` is the batch
    contract's frame order (``gala_exp.batch.FRAMES``): the pair is (t, t + k), k = round(goal_offset_s * fps)."""
    from gala_exp.batch import FRAMES

    data = thaw(freeze(data))
    missing = [k for k in (*_FROM_CONFIG, "sources", "embodiments") if k not in data]
    if missing:
        raise KeyError(f"data_contract: the data config has no {missing}; is it a GalaDataModule config?")
    generated = bool(data.get("build_if_missing"))
    version = None
    if generated:
        from gala_exp.synth.mini.corpus import CORPUS_VERSION

        version = CORPUS_VERSION
    out: dict[str, Any] = {
        "corpus": None if corpus is None else str(corpus),
        "corpus_version": version,
        "corpus_seed": int(data["mini_seed"]) if generated else None,
        "corpus_scale": str(data["mini_scale"]) if generated else None,
        "sources": builtins.list(data["sources"]),  # their order is the `dataset` id
        "embodiments": builtins.list(data["embodiments"]),  # the `embodiment` id vocabulary
        **{k: data[k] for k in _FROM_CONFIG},
        "frames": builtins.list(FRAMES),
    }
    assert tuple(out) == CONTRACT_KEYS, (tuple(out), CONTRACT_KEYS)  # the card's schema names them
    return out


def fingerprint_pool(data_cfg: DictConfig, batches: int = FINGERPRINT_BATCHES) -> dict[str, Any]:
    """The first ``batches`` validation batches of ``data_cfg``, as the model sees them (``make_geometry``, no
    augmentation), on the CPU, concatenated: the pool :func:`gala_exp.zoo.fingerprint.make` picks its samples from.
    Loaded in this process (no workers), in the fixed validation order."""
    with_overrides = OmegaConf.merge(data_cfg, {"num_workers": 0, "persistent_workers": False, "pin_memory": False})
    dm = hydra.utils.instantiate(with_overrides)
    dm.prepare_data()
    dm.setup("validate")
    out: list[dict[str, Any]] = []
    for i, b in enumerate(dm.val_dataloader()):
        if i >= batches:
            break
        out.append(dm.make_geometry(b, train=False))
    if not out:
        raise ValueError("fingerprint: the data config's validation split has no batches")
    return {k: (torch.cat([b[k] for b in out]) if isinstance(out[0][k], torch.Tensor)
                else [x for b in out for x in b[k]]) for k in out[0]}


def entry_config(c: zoo.Card) -> DictConfig:
    """The composed config of ``python run.py <card.config.overrides>`` (the command that built the entry), outside
    a Hydra run: locations at the repository's defaults, run directories in a temporary folder."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import gala_exp.config  # noqa: F401  (registers the schemas and the resolver conf/ names, as run.py does)

    repo = Path(__file__).resolve().parents[3]
    root = os.environ.get("GALA_ROOT", str(repo))
    tmp = tempfile.mkdtemp(prefix="gala_fingerprint_")
    paths = [f"paths.root_dir={root}", f"paths.output_dir={tmp}", f"paths.work_dir={tmp}"]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(repo / "conf"), version_base="1.3"):
            return compose(config_name="config", overrides=[*paths, *c.config.overrides])
    finally:
        GlobalHydra.instance().clear()


def write_fingerprint(name: str, *, zoo_dir: str | os.PathLike | None = None) -> zoo.Card:
    """Rewrite ``name``'s fingerprint and data contract without retraining: compose the card's own command line
    (:func:`entry_config`), load the entry (hash-checked), pick the samples from its data config's validation pairs
    and write them with the outputs (:func:`gala_exp.zoo.write_fingerprint`). The weights are not touched.
    ``python -m gala_exp.tasks.publish fingerprint NAME [NAME ...]`` (:func:`main`)."""
    from gala_exp.zoo import fingerprint as fp

    c = zoo.card(name, zoo_dir=zoo_dir)
    cfg = entry_config(c)
    model = zoo.load(name, zoo_dir=zoo_dir)
    contract = data_contract(OmegaConf.to_container(cfg.data, resolve=True), corpus=str(c.data["dataset"]))
    tensors = fp.make(model, fingerprint_pool(cfg.data))
    return zoo.write_fingerprint(name, tensors, data_contract=contract, zoo_dir=zoo_dir)



def _stage1_record(node: Any) -> dict[str, Any] | None:
    """Name, weights digest, training steps and code version of a stage-1 tokenizer config node (a zoo entry's
    card, or a checkpoint file's sha256)."""
    if node is None:
        return None
    node = dict(node)
    target = str(node.get("_target_", ""))
    if target == "gala_exp.zoo.load":
        c = zoo.card(str(node["name"]))
        return {"source": f"zoo:{c.name}", "sha256": c.weights.sha256, "steps": int(c.data.get("steps", 0)),
                "code_version": c.code_version}
    path = node.get("source") or node.get("ckpt_path") or node.get("path")
    if path and Path(str(path)).is_file():
        return {"source": str(path), "sha256": file_sha256(str(path)), "steps": None, "code_version": None}
    return {"source": target, "sha256": None, "steps": None, "code_version": None}


def text_tokenizer_record(tokenizer_node: Any) -> dict[str, Any]:
    """The text tokenizer a stage-2 model reads, by digest: the pinned tiny BPE's shipped file, or the local model
    directory's ``tokenizer.json`` (None where the directory has none)."""
    from gala_exp.models.vla import tokenizer as tk
    from gala_exp.models.vla.backbone import resolve_model_dir

    node = dict(tokenizer_node or {})
    if not node.get("pretrained", True):
        size = int(node.get("vocab_size", 768))
        if size != 768:
            return {"source": f"tiny_bpe (vocab_size {size}, trained on load)", "sha256": None}
        return {"source": f"gala_exp/models/vla/{tk.TINY_BPE_FILE.name}", "sha256": tk.TINY_BPE_SHA256}
    root = resolve_model_dir(node.get("path"))
    file = None if root is None else root / "tokenizer.json"
    if file is None or not file.is_file():
        return {"source": str(root), "sha256": None}
    return {"source": str(file), "sha256": file_sha256(file)}


def stage2_record(model_cfg: DictConfig, model: Any) -> dict[str, Any]:
    """What a stage-2 card records beside its data contract: the frozen stage-1 tokenizer (and the separate visual
    one) by digest and step count (Table VII's 35,000 for the paper's), the text tokenizer by digest, the bridge
    streams, and each embodiment's head slot. The normalisation statistics are in ``config.resolved.metadata``
    (they build into the model)."""
    node = OmegaConf.to_container(model_cfg, resolve=True)
    meta = dict(model.model.metadata or {})
    return {"tokenizer": _stage1_record(node.get("stage1")), "visual_tokenizer": _stage1_record(node.get("visual_stage1")),
            "text_tokenizer": text_tokenizer_record(node.get("tokenizer")),
            "bridge_streams": model.spec.to_list(),
            "embodiment_ids": {k: int(v["embodiment_id"]) for k, v in meta.items()}}


#: Top-level config nodes a finished run must share with the publishing command (what made the weights).
_RECIPE_NODES = ("model", "data", "trainer", "stage", "seed")
# what a run shows and where it writes, not what it learns
_DISPLAY_KEYS = ("enable_progress_bar", "enable_model_summary", "log_every_n_steps", "default_root_dir")
# how a trained head samples, not what it learned: a recipe's inference setting may differ from its run's
_INFERENCE_KEYS = ("inference_noise_scale", "num_inference_timesteps")


def finished_run(ckpt_path: str, cfg: DictConfig, *, key: str = "publish.ckpt_path",
                 require_clean: bool = True) -> tuple[dict[str, Any], str, str | None]:
    """(metrics, checkpoint, code version) of a finished run whose checkpoint ``key`` (the config key that names it,
    for the errors) names, after checking that its composed config (``<run>/.hydra/config.yaml``) has this
    command's recipe: the same resolved ``model``, ``data``, ``trainer``, ``stage`` and ``seed`` (else a ValueError
    naming the nodes that differ; the head's sampling keys and display settings aside). The card then records the
    run's own git sha (its metrics.json), not the publishing checkout's; ``require_clean`` refuses a run made from
    a modified tree (a reuse that records the sha may accept one)."""
    import json

    from gala_exp.sources import run_config_of

    ckpt = Path(ckpt_path)
    if not ckpt.is_file():
        raise FileNotFoundError(f"{key}: no checkpoint at {ckpt}")
    config_path = run_config_of(ckpt)  # <run>/.hydra/config.yaml
    run_cfg = OmegaConf.load(config_path)
    mine = OmegaConf.to_container(cfg, resolve=True)
    theirs = OmegaConf.to_container(run_cfg, resolve=True)
    for c in (mine, theirs):  # display, output and sampling settings do not change the weights
        for k in _DISPLAY_KEYS:
            (c.get("trainer") or {}).pop(k, None)
        for k in _INFERENCE_KEYS:
            ((c.get("model") or {}).get("action_head") or {}).pop(k, None)
    differ = [k for k in _RECIPE_NODES if mine.get(k) != theirs.get(k)]
    if differ:
        raise ValueError(f"{key}: the run of {ckpt} differs from this command's recipe in {differ}; "
                         f"use only a run of exactly this recipe (or drop {key} to train it here)")
    record = json.loads((config_path.parents[1] / "metrics.json").read_text())
    if record.get("status") != "ok":
        raise ValueError(f"{key}: the run of {ckpt} did not finish (status {record.get('status')!r})")
    sha = record.get("git_sha")
    if require_clean and (sha is None or str(sha).endswith("-dirty")):
        raise ValueError(f"{key}: the run of {ckpt} was made from {sha!r}, not a clean commit")
    return dict(record.get("metrics", {})), str(ckpt), str(sha)


def closed_loop_metrics(eval_dir: str | os.PathLike, ckpt: str, *, seeds: list[int],
                        sampling: Mapping[str, Any] | None = None) -> list[dict[str, Any]]:
    """Card metric entries for a finished closed-loop evaluation of ``ckpt`` (``python run.py experiment=eval
    evaluator=sim_mini ckpt_path=<ckpt>`` wrote ``eval_dir``): ``closed_loop/success`` (the unweighted mean over
    tasks, App. C) and ``closed_loop/success/<task>`` per task, each protocol naming the episodes, the steps, the
    actions per query, the evaluation seed, and per task its successes out of n with the Wilson 95% interval.

    Refuses an evaluation that did not finish, one of another checkpoint (its ``ckpt_path``, compared by file
    content) and one that sampled otherwise than the published model will (``sampling``,
    :func:`gala_exp.models.vla.action_head.head_sampling`:
    its recorded noise scale and Euler steps). Errored episodes count as failures; each protocol says how many there
    were."""
    import json

    root = Path(eval_dir)
    record_path = root / "sim" / "metrics.json"
    if not record_path.is_file():
        raise FileNotFoundError(f"publish.closed_loop: no {record_path} (a finished experiment=eval "
                                "evaluator=sim_mini run directory)")
    record = json.loads(record_path.read_text())
    if record.get("status") != "ok" or not record.get("per_task"):
        raise ValueError(f"publish.closed_loop: {record_path} is not a finished evaluation "
                         f"(status {record.get('status')!r})")
    run_cfg = OmegaConf.load(root / ".hydra" / "config.yaml")
    evaluated = run_cfg.get("ckpt_path")
    if not evaluated or not Path(str(evaluated)).is_file():
        raise ValueError(f"publish.closed_loop: the evaluation in {root} names no checkpoint file (ckpt_path "
                         f"{evaluated!r}); evaluate the published run's checkpoint with ckpt_path=")

    if file_sha256(str(evaluated)) != file_sha256(ckpt):
        raise ValueError(f"publish.closed_loop: the evaluation in {root} is of {evaluated}, not of the published "
                         f"checkpoint {ckpt}")
    if sampling is not None:
        policy = json.loads((root / "sim" / "eval_config.json").read_text()).get("policy") or {}
        used = {"noise_scale": float(policy.get("noise_scale", 1.0)),
                "num_steps": int(policy.get("num_steps") or sampling["num_steps"])}
        if used != dict(sampling):
            raise ValueError(f"publish.closed_loop: the evaluation in {root} sampled with {used}, the published "
                             f"model samples with {dict(sampling)}: evaluate it with those settings (ckpt_inference.*)")
    proto = record["protocol"]
    where = (f"App. C closed loop: {proto['episodes']} episodes per task, {proto['max_steps']} steps, "
             f"{proto['action_steps']} actions per query, evaluation seed {proto['seed']}")
    if sampling is not None:
        where += f", x_0 = {sampling['noise_scale']:g} x noise, {sampling['num_steps']} Euler steps"
    total = sum(int(t["n"]) for t in record["per_task"])
    wins = sum(int(t["successes"]) for t in record["per_task"])
    errors = sum(int(t["errors"]) for t in record["per_task"])
    out = [{"name": "closed_loop/success", "value": float(record["metrics"]["success_rate_mean"]),
            "evaluator": "sim_mini", "protocol": f"{where}; {wins}/{total} episodes succeeded, {errors} errored "
            "(counted as failures); mean over tasks", "seeds": list(seeds), "split": "closed_loop"}]
    for t in record["per_task"]:
        name = str(t["task"]).split("/")[-1]
        out.append({"name": f"closed_loop/success/{name}", "value": float(t["rate"]), "evaluator": "sim_mini",
                    "protocol": f"{where}; {t['successes']}/{t['n']}, Wilson 95% [{t['low']:.3f}, {t['high']:.3f}]"
                                f", {t['errors']} errored", "seeds": list(seeds), "split": "closed_loop"})
    return out


def publish(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """Train stage 1, evaluate the result, publish it as a zoo entry (module docstring).

    1. ``gala_exp.tasks.fit.fit(cfg)`` trains stage 1 on ``cfg.data`` and returns its checkpoint;
    2. the model is rebuilt from ``cfg.model`` and the checkpoint's weights loaded strictly;
    3. ``cfg.evaluator`` (the recon evaluator) measures it (``gala_exp.eval.evaluate.run_evaluator``);
    4. a fingerprint is taken (a few validation pairs of ``cfg.data`` and the model's outputs on them) and the data
       contract read from ``cfg.data`` (``gala_exp.zoo.contract``);
    5. :func:`gala_exp.zoo.publish` writes ``<publish.zoo_dir>/<arch>.<tag>.{safetensors,yaml,fingerprint.safetensors}``
       with those metrics.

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
                     if not o.lstrip("+~").startswith(("paths.", "hydra.", "hydra/", "publish.zoo_dir=",
                                                       "publish.ckpt_path="))]
    if not job_overrides:
        job_overrides = list(pc.get("overrides") or ["experiment=zoo_publish", f"model={arch}"])

    code_version = None
    if pc.get("ckpt_path"):  # a finished run of exactly this recipe: publish it without training again
        fit_metrics, ckpt, code_version = finished_run(str(pc.ckpt_path), cfg)
    else:
        fit_metrics, ckpt = fit_task.fit(cfg)
    if not ckpt:
        raise ValueError("zoo_publish: fit saved no checkpoint to publish; keep callbacks.model_checkpoint on")
    model = load_checkpoint(ckpt, cfg.model)  # this run's own Lightning checkpoint, strictly

    evaluator = hydra.utils.instantiate(cfg.evaluator)
    results = run_evaluator(evaluator, model, cfg, ModelSource(ckpt_path=str(ckpt)))
    data_overrides = [o for o in job_overrides if o.startswith(("data=", "data.", "+data."))]
    from gala_exp.zoo import fingerprint as fp

    contract = data_contract(OmegaConf.to_container(cfg.data, resolve=True), corpus=str(dataset))
    fingerprint = None
    if fp.fingerprintable(model):
        fingerprint = fp.make(model.cpu().eval(), fingerprint_pool(cfg.data))
    else:  # only stage-1 models have the outputs a fingerprint stores
        log.warning("publishing %s without a fingerprint: %s is not a stage-1 LatentActionModule", name,
                    type(model).__name__)
    resolved = OmegaConf.to_container(cfg.model, resolve=True)
    data = {"dataset": str(dataset), "seed": int(cfg.seed), "steps": int(fit_metrics.get("global_step", 0)),
            "overrides": data_overrides, "contract": contract}
    if fp.is_vla(model):  # stage 2: the statistics build into the model; the card names the frozen tokenizer
        resolved["metadata"] = model.model.metadata
        data["stage2"] = stage2_record(cfg.model, model)
    metrics = card_metrics(results, evaluator, seeds=[int(cfg.seed)])
    if pc.get("closed_loop"):  # a closed-loop evaluation of this very checkpoint (experiment=eval evaluator=sim_mini)
        metrics += closed_loop_metrics(str(pc.closed_loop), str(ckpt), seeds=[int(cfg.seed)],
                                       sampling=head_sampling(cfg.model.get("action_head")))
    c = zoo.publish(
        model, name=name, description=str(pc.description).format(arch=arch, tag=pc.tag), overrides=job_overrides,
        resolved_config=resolved, data=data,
        metrics=metrics,
        license=str(pc.license), zoo_dir=pc.get("zoo_dir"), paper=pc.get("paper"), notes=pc.get("notes"),
        url=pc.get("url"), hub_id=pc.get("hub_id"), fingerprint=fingerprint, code_version=code_version,
    )
    print(f"published {c.name}: {zoo.zoo_root(pc.get('zoo_dir')) / c.weights.file} ({c.weights.size} bytes, sha256 "
          f"{c.weights.sha256})")
    return {**results, "global_step": int(fit_metrics.get("global_step", 0))}, str(ckpt)


def main(argv: list[str] | None = None) -> int:
    """``python -m gala_exp.tasks.publish fingerprint NAME [NAME ...] [--zoo-dir DIR]``: rewrite the entries'
    fingerprints and data contracts (:func:`write_fingerprint`; no training). Check them with
    ``python -m gala_exp.zoo fingerprint``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m gala_exp.tasks.publish")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("fingerprint", help="(re)write zoo entries' fingerprints and data contracts")
    p.add_argument("names", nargs="+")
    p.add_argument("--zoo-dir", default=None)
    args = parser.parse_args(argv)
    for n in args.names:
        c = write_fingerprint(n, zoo_dir=args.zoo_dir)
        print(f"wrote {n}: {c.fingerprint.file} ({c.fingerprint.size} bytes, {c.fingerprint.samples} samples, "
              f"sha256 {c.fingerprint.sha256})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
