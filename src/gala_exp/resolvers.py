"""The OmegaConf resolver ``gala``: how the YAML configs read the registries instead of re-spelling them.

    ${gala:embodiments}        the embodiment id vocabulary (gala_exp.embodiments)
    ${gala:num_embodiments}    its length
    ${gala:methods}            the registered methods as one sweep value, ``gala,gala_wo_pc,...``
    ${gala:methods,sim}        their tokenizer choices of one zoo tag, ``gala_sim,gala_wo_pc_sim,...``
    ${gala:zoo_checkpoints}    {method: "zoo:<method>.<tag>"}, the published entry of every method
                               (these three: gala_exp.models.methods)
    ${gala:gr1_released_order} the GR-1 body parts in the released key order (gala_exp.contracts.gr1)
    ${gala:cpu_precision}      bf16-mixed where the CPU computes bf16 natively, else 32-true (gala_exp.trainer)

Each registry adds its keys with :func:`add` when it is imported; :func:`register_resolver` installs the resolver
once. Values are computed at resolution time, so a config resolved after a registration sees it. Standard library
only (omegaconf is imported when the resolver is installed or a list is returned).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["add", "keys", "register_resolver", "value"]

_VALUES: dict[str, Callable[[], Any]] = {}


def add(key: str, fn: Callable[[], Any]) -> None:
    """``${gala:<key>}`` -> ``fn()`` (a list or dict is returned as a ListConfig / DictConfig: OmegaConf can only
    put a container in place)."""
    _VALUES[key] = fn


def keys() -> list[str]:
    return sorted(_VALUES)


def value(key: str, *args: Any) -> Any:
    """``${gala:<key>}`` or ``${gala:<key>,<arg>,...}`` -> the registered function of ``key`` called with the args."""
    if key not in _VALUES:
        raise KeyError(f"${{gala:{key}}}: unknown key; known: {', '.join(keys())}")
    out = _VALUES[key](*args)
    if isinstance(out, (list, tuple)):
        from omegaconf import ListConfig

        return ListConfig(list(out))
    if isinstance(out, dict):
        from omegaconf import DictConfig

        return DictConfig(out)
    return out


def register_resolver() -> None:
    """Install the OmegaConf resolver ``gala`` (once)."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("gala"):
        OmegaConf.register_new_resolver("gala", value)
