"""Config or checkpoint -> model: the one way every model of the framework is built and its weights loaded.

::

    model config node (cfg.model, a zoo card's config.resolved) ──► instantiate_model ──► nn.Module
    + a Lightning checkpoint's state_dict                        ──► load_checkpoint  ──► keys and shapes checked
                                                                                         ──► load_state_dict(strict)

The fit task, the zoo (``gala_exp.zoo.load`` / ``publish``), the eval task and the motion probe all build through
:func:`instantiate_model`, so a model means the same thing wherever it is built. Weights always load strictly, and
every check happens before any tensor is copied (:func:`load_state_dict_strict`), so a caller never holds a
half-loaded model.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # torch and hydra load lazily: the zoo's CLI (`python -m gala_exp.zoo list`) re-exports this module
    import torch

__all__ = ["NotAModuleError", "StateDictMismatchError", "check_state_dict", "instantiate_model", "load_checkpoint",
           "load_state_dict_strict"]

_LIST_LIMIT = 12  # names shown per category in a mismatch message


class StateDictMismatchError(ValueError, RuntimeError):
    """The weights do not fit the model the config builds (missing / unexpected keys, shapes). A RuntimeError too,
    as torch's own ``load_state_dict(strict=True)`` raises, so code catching that catches this."""


class NotAModuleError(TypeError):
    """A model config node that builds something other than a ``torch.nn.Module``."""


def _plain(value: Any) -> Any:
    """Read-only mappings (``MappingProxyType``) and tuples -> plain dicts and lists, recursively."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def instantiate_model(node: Any, *, what: str = "the model config") -> torch.nn.Module:
    """The ``torch.nn.Module`` a model config node builds (``hydra.utils.instantiate``), freshly initialised.

    ``node``: a ``DictConfig`` (e.g. ``cfg.model``: interpolations resolve against its run's config) or plain /
    read-only mapping data with every value resolved (a zoo card's ``config.resolved``). ``what`` names the source
    in the error raised when the node builds something that is not a module."""
    import hydra
    import torch
    from omegaconf import OmegaConf

    if not OmegaConf.is_config(node):
        node = OmegaConf.create(_plain(node))
    model = hydra.utils.instantiate(node)
    if not isinstance(model, torch.nn.Module):
        raise NotAModuleError(f"{what}: the config builds a {type(model).__name__}, not a torch.nn.Module")
    return model


def _names(keys: Sequence[str]) -> str:
    shown = ", ".join(keys[:_LIST_LIMIT])
    return f"[{shown}{f', ... and {len(keys) - _LIST_LIMIT} more' if len(keys) > _LIST_LIMIT else ''}]"


def check_state_dict(expected: Mapping[str, torch.Tensor], given: Mapping[str, torch.Tensor], *,
                     source: str) -> None:
    """Raise :class:`StateDictMismatchError` unless ``given`` has exactly ``expected``'s keys and shapes.

    The message lists the missing keys, the unexpected keys and every shape mismatch (``key: weights (a, b) vs
    model (c, d)``), so one error says everything that is wrong.
    """
    missing = sorted(set(expected) - set(given))
    unexpected = sorted(set(given) - set(expected))
    shapes = [f"{k}: weights {tuple(given[k].shape)} vs model {tuple(expected[k].shape)}"
              for k in sorted(set(expected) & set(given)) if tuple(given[k].shape) != tuple(expected[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"{len(missing)} missing key(s) {_names(missing)}")
        if unexpected:
            parts.append(f"{len(unexpected)} unexpected key(s) {_names(unexpected)}")
        if shapes:
            parts.append(f"{len(shapes)} shape mismatch(es) {_names(shapes)}")
        raise StateDictMismatchError(f"{source} does not fit the model built from its config: " + "; ".join(parts)
                                     + ". Nothing was loaded.")


def load_state_dict_strict(model: torch.nn.Module, state: Mapping[str, torch.Tensor], *, source: str) -> None:
    """``model.load_state_dict(state, strict=True)`` after :func:`check_state_dict`, so that a mismatch leaves
    ``model`` untouched (torch alone would copy the matching tensors first)."""
    check_state_dict(model.state_dict(), state, source=source)
    model.load_state_dict(state, strict=True)


WEIGHTS = ("state_dict", "current_model_state")


def load_checkpoint(ckpt: str | os.PathLike, node: Any, *, weights: str = "state_dict") -> torch.nn.Module:
    """The model ``node`` builds (:func:`instantiate_model`) with the weights of the Lightning checkpoint ``ckpt``
    (its ``state_dict``, or the file itself when it is a bare state dict) loaded strictly; in eval mode.

    ``weights="current_model_state"`` loads the raw weights of a run trained with weight averaging (Lightning's
    ``EMAWeightAveraging`` saves the average as ``state_dict`` and the weights it trained as
    ``current_model_state``); a checkpoint without that key is refused by name.

    The checkpoint is one this framework wrote (a run's own ``.ckpt``), so it is read with ``weights_only=False``."""
    import torch

    if weights not in WEIGHTS:
        raise ValueError(f"weights={weights!r}: expected one of {WEIGHTS}")
    ckpt = Path(ckpt)
    if not ckpt.exists():
        raise FileNotFoundError(f"checkpoint {ckpt} does not exist")
    model = instantiate_model(node, what=f"the config of checkpoint {ckpt}")
    state = torch.load(ckpt, map_location="cpu", weights_only=False)
    if weights != "state_dict" and weights not in state:
        raise KeyError(f"checkpoint {ckpt} has no {weights!r} (it was not trained with weight averaging, "
                       f"callbacks.ema); its keys: {sorted(state)}")
    load_state_dict_strict(model, state.get(weights, state), source=f"checkpoint {ckpt} ({weights})")
    if "state_dict" in state and callable(getattr(model, "on_load_checkpoint", None)):
        model.on_load_checkpoint(state)  # what rides beside the weights (a VLA's statistics, codebook generators)
    return model.eval()


def data_overrides_for(model: torch.nn.Module, data_node: Any) -> dict[str, Any]:
    """The data-config values a loaded ``model`` dictates, for the keys ``data_node`` (``cfg.data``) has: the
    keypoint frame its hand-motion variant reads (``keypoint_frame``: "start" builds ``keypoints_in_start``; "own"
    for every other model). The data configs read it from ``model.geometry``, but an evaluation or a probe loads its
    model from a checkpoint or a zoo card, not from ``cfg.model``, so the loaded model decides."""
    geometry = getattr(model, "geometry", None)
    wanted = {"keypoint_frame": str(getattr(geometry, "keypoint_frame", "own"))}
    return {k: v for k, v in wanted.items() if k in data_node}

