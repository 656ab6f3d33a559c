"""The `eval` task: measure a zoo entry (or a Lightning checkpoint) with ``cfg.evaluator``, without training.

::

    python run.py experiment=eval zoo=gala.mini evaluator=recon
    python run.py experiment=eval zoo=metis.mini evaluator=motion_probe
    python run.py experiment=eval ckpt_path=logs/train/runs/<time>/checkpoints/last.ckpt evaluator=recon

The model comes from :func:`gala_exp.eval.evaluate.load_model`, the evaluator from its `_target_` node
(``conf/evaluator/``); the numbers go to stdout as a table and to ``metrics.json``.
"""

from __future__ import annotations

import logging
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from gala_exp.eval.evaluate import format_table, load_model, model_source, run_evaluator
from gala_exp.tasks.runs import hydra_choices

log = logging.getLogger(__name__)

__all__ = ["data_differences", "evaluate", "evaluate_policy"]


def data_differences(card: Any, cfg: DictConfig, data_choice: str | None = None) -> list[str]:
    """How the run's data config differs from what zoo entry ``card`` was trained for: its ``data.dataset`` (the
    ``data`` group choice, ``data_choice`` or the running job's) and every field of its ``data.contract``
    (``gala_exp.zoo.contract``; a card without one is compared by dataset name only)."""
    from gala_exp.tasks.publish import data_contract
    from gala_exp.zoo.contract import contract_differences

    data = data_choice if data_choice is not None else hydra_choices().get("data")
    diffs = []
    if data is not None and data != card.data.get("dataset"):
        diffs.append(f"dataset: card {card.data.get('dataset')!r}, data config {data!r}")
    contract = card.data.get("contract")
    if contract is not None and cfg.get("data") is not None:
        current = data_contract(OmegaConf.to_container(cfg.data, resolve=True), corpus=data)
        diffs += [d for d in contract_differences(contract, current) if not d.startswith("corpus:")]
    return diffs


def evaluate(cfg: DictConfig) -> tuple[dict[str, float], str]:
    """The ``eval`` task (module docstring). Returns (metrics, source label) for ``gala_exp.tasks.main``'s
    metrics.json.

    The data come from ``cfg.data``: evaluate a zoo entry on the data it was trained for (its card's ``data`` and
    ``data.contract``; a different data config is allowed, and every difference is logged as a warning
    (:func:`data_differences`), since sizes such as ``num_points`` must still agree).
    """
    if cfg.get("evaluator") is None:
        raise ValueError("evaluate: no evaluator configured; add evaluator=recon, evaluator=motion_probe or "
                         "evaluator=sim_mini")
    if _is_policy_evaluator(cfg.evaluator):
        return evaluate_policy(cfg)
    source = model_source(cfg)
    if source.zoo is not None:
        from gala_exp import zoo

        card = zoo.card(source.zoo)  # unknown names fail here, with the closest ones, before any work
        diffs = data_differences(card, cfg)
        if diffs:
            log.warning("evaluating %s on a data config that differs from its card's data contract (the card's "
                        "metrics do not apply): %s", card.name, "; ".join(diffs))
    model = load_model(source, cfg)
    evaluator = hydra.utils.instantiate(cfg.evaluator)
    metrics = run_evaluator(evaluator, model, cfg, source)
    print(format_table(metrics, title=f"{getattr(evaluator, 'name', 'evaluator')} on {source.label}"))
    return metrics, source.label


def _is_policy_evaluator(node: DictConfig) -> bool:
    """Whether the evaluator node builds a policy evaluator (its class says ``needs_policy``), without building it."""
    target = node.get("_target_") if isinstance(node, DictConfig) else None
    if not target:
        return False
    try:
        cls = hydra.utils.get_class(str(target))
    except Exception:  # noqa: BLE001 - not a class (a function target): a model evaluator
        return False
    return bool(getattr(cls, "needs_policy", False))


def _vla_source(cfg: DictConfig) -> tuple[str, dict] | None:
    """(``zoo:<name>`` / the checkpoint path, the model's action-head settings) when ``zoo=`` / ``ckpt_path=`` names a
    stage-2 VLA (a policy); None when neither is given; a stage-1 model there is an error (it is not a policy)."""
    if not cfg.get("zoo") and not cfg.get("ckpt_path"):
        return None
    source = model_source(cfg)  # exactly one of them
    zoo_name, ckpt = source.zoo, source.ckpt_path
    if zoo_name:
        from gala_exp import zoo

        model = dict(zoo.card(zoo_name).config.resolved)
    else:
        import json
        from pathlib import Path

        from omegaconf import OmegaConf

        from gala_exp.sources import run_config_of

        path = Path(str(ckpt))
        if path.is_dir():  # a released-layout directory is a VLA by construction
            config = path / "config.json"
            head = json.loads(config.read_text()).get("action_head_cfg", {}) if config.is_file() else {}
            return str(path), dict(head)
        config = cfg.get("ckpt_config") or run_config_of(path)
        model = OmegaConf.to_container(OmegaConf.load(config).model, resolve=False)
    target = str(model.get("_target_", ""))
    if not target.endswith("VLAModule"):
        raise ValueError(f"evaluate: a simulation evaluator measures a policy; {zoo_name or ckpt} is a stage-1 model "
                         f"({target}), not one. Pass a stage-2 VLA (zoo=gala_vla.mini, ckpt_path=<stage-2 run>/"
                         "checkpoints/last.ckpt), policy=scripted|random|constant|replay, or "
                         "evaluator.server.port=<port> for a policy served by `python run.py experiment=serve_policy`")
    return source.label, dict(model.get("action_head") or {})


def evaluate_policy(cfg: DictConfig) -> tuple[dict[str, float], str]:
    """A simulation evaluator (``needs_policy``, e.g. ``evaluator=sim_mini``): measure ``cfg.policy`` — or the policy
    served at ``evaluator.server`` — in closed loop. Returns (metrics, policy label) for metrics.json."""
    vla = _vla_source(cfg)
    vla_source, head = vla if vla is not None else (None, {})
    evaluator = hydra.utils.instantiate(cfg.evaluator, _convert_="all")
    policy = evaluator.policy_from_server()
    identity: dict | None = None
    if policy is not None:
        label = f"policy server {policy.address}"
        identity = policy.describe()
        if cfg.get("policy") is not None:
            log.warning("evaluator.server is set: the served policy is evaluated, cfg.policy (%s) is not",
                        cfg.policy.get("_target_"))
    else:
        if vla_source is not None:
            if cfg.get("policy") is not None:
                raise ValueError(f"evaluate: both a stage-2 model ({vla_source}) and policy= are given; pass one")
            import functools

            from gala_exp.models.vla.action_head import head_sampling
            from gala_exp.policies.vla import VLAPolicy, vla_identity

            weights = str(cfg.get("ckpt_weights") or "state_dict")
            inference = dict(cfg.get("ckpt_inference") or {})
            unknown = sorted(set(inference) - {"num_steps", "noise_scale"})
            if unknown:
                raise ValueError(f"ckpt_inference: unknown keys {unknown} (it takes num_steps, noise_scale)")
            steps, scale = inference.get("num_steps"), inference.get("noise_scale")
            # recorded: the steps as given (None: the head's own) and the noise scale in effect (the model's own
            # inference_noise_scale unless given), so two evaluations of one model at two scales never mix
            used = head_sampling(head)["noise_scale"] if scale is None else float(scale)
            policy = functools.partial(VLAPolicy, module=vla_source, config=cfg.get("ckpt_config"), seed=int(cfg.seed),
                                       weights=weights, num_steps=steps, noise_scale=scale)
            label = (f"VLA {vla_source}" + ("" if weights == "state_dict" else f" ({weights})")
                     + ("" if steps is None else f", num_steps={steps}")
                     + ("" if scale is None else f", noise_scale={used}"))
            identity = vla_identity(vla_source, seed=int(cfg.seed), weights=weights, num_steps=steps, noise_scale=used)
        elif cfg.get("policy") is None:
            raise ValueError(f"evaluate: evaluator {getattr(evaluator, 'name', '?')!r} needs a policy: pass "
                             "policy=scripted (the embedded suite's expert), policy=random, policy=constant, "
                             "policy=replay, or evaluator.server.port=<port> for a served one")
        else:
            policy = hydra.utils.instantiate(cfg.policy, _convert_="all")  # a policy, or a factory (per worker)
            label = f"policy {hydra_choices().get('policy') or cfg.policy.get('_target_')}"
    try:
        if identity is not None:
            identity["label"] = label
        metrics = evaluator(policy=policy, out_dir=cfg.paths.output_dir, identity=identity)
    finally:
        close = getattr(policy, "close", None)
        if callable(close):
            close()
    print(format_table(metrics, title=f"{getattr(evaluator, 'name', 'evaluator')} on {label}"))
    return metrics, label
