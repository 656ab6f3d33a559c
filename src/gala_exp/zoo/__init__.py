"""The model zoo (docs/design.md §13): ``zoo/<arch>.<tag>.yaml`` cards, safetensors weights, strict hashed loading.

::

    zoo/
      gala.mini.yaml              the card: what built it (overrides + resolved model config), data, weights hash,
      gala.mini.safetensors       metrics with evaluator and protocol, license; the weights (state dict, normaliser
                                  statistics included: they are buffers)

    gala_exp.zoo.card    the card schema (Card, Weights, Metric), its validation and YAML form
    gala_exp.zoo.store   list, card, verify (size + sha256), load (strict), publish, write / check_fingerprint
    gala_exp.zoo.fingerprint  stored inputs + the model's outputs on them, and their comparison
    gala_exp.zoo.contract     how a data contract (the card's data.contract) differs from another
    gala_exp.zoo.cli     python -m gala_exp.zoo list | verify [NAME] | show NAME | fingerprint [NAME]

Names are ``arch.tag`` (timm's convention): the architecture (a ``conf/model`` option: ``gala``, ``gala_wo_pc``,
``opfa``, ``metis``, ``native_kinematics``), then the recipe and data that made the weights (``mini``: stage 1 on
the embedded mini corpus). The zoo is a leaf store: it imports no task and no evaluator. One command rebuilds an
entry (trains, evaluates, publishes: the ``publish`` task, ``gala_exp.tasks.publish``; see ``zoo/README.md``)::

    python run.py experiment=zoo_publish model=gala
"""

from gala_exp.models.factory import StateDictMismatchError, check_state_dict, load_state_dict_strict
from gala_exp.zoo.card import CARD_VERSION, Card, CardError, Fingerprint, Metric, ModelConfig, Weights
from gala_exp.zoo.cli import main
from gala_exp.zoo.store import (
    IntegrityError,
    UnknownEntryError,
    WeightsNotFoundError,
    build,
    card,
    check_fingerprint,
    fingerprint_path,
    list,
    load,
    publish,
    verify,
    weights_path,
    write_fingerprint,
    zoo_root,
)

__all__ = [
    "CARD_VERSION", "Card", "CardError", "Fingerprint", "IntegrityError", "Metric", "ModelConfig",
    "StateDictMismatchError", "UnknownEntryError", "Weights", "WeightsNotFoundError", "build", "card",
    "check_fingerprint", "check_state_dict", "fingerprint_path", "list", "load", "load_state_dict_strict", "main",
    "publish", "verify", "weights_path", "write_fingerprint", "zoo_root",
]
