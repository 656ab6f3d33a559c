"""A zoo entry's data contract (the card's ``data.contract``): the corpus and every data setting its inputs depend on.

The publish task records it from the run's resolved data config (``gala_exp.tasks.publish.data_contract``: that
reads the data package's constants, which the zoo does not import); ``experiment=eval zoo=<name>`` compares the
user's data config with it and warns about every difference (a model evaluated on other clouds, image sizes or
pair frames measures something else than its card's metrics, even where the shapes still fit). Plain data.
"""

from __future__ import annotations

import builtins
from collections.abc import Mapping
from typing import Any

from gala_exp.zoo.card import CONTRACT_KEYS, thaw

__all__ = ["contract_differences"]


def contract_differences(card_contract: Mapping[str, Any], current: Mapping[str, Any]) -> builtins.list[str]:
    """``key: card X, data config Y`` for every contract field that differs (``corpus`` only when both name one)."""
    bad = []
    for k in CONTRACT_KEYS:
        a, b = thaw(card_contract.get(k)), thaw(current.get(k))
        if k == "corpus" and (a is None or b is None):
            continue
        if a != b:
            bad.append(f"{k}: card {a!r}, data config {b!r}")
    return bad
