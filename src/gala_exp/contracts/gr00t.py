"""GR00T's observation/action contract for the GR-1 layout: keys, the modality config, observation checks and
the batch helpers (docs/design.md §5). numpy only — it runs inside RoboCasa's own environment too.

The layout is GR00T's ``gr1`` / RoboCasa GR-1 tabletop one (:mod:`gala_exp.contracts.gr1`)::

    observation (one env, unbatched)                      action (one chunk)
      video.ego_view                 (H, W, 3) uint8        action.left_arm    (16, 7) float  absolute joint targets
      state.left_arm / right_arm     (7,)  float            action.right_arm   (16, 7)
      state.left_hand / right_hand   (6,)  float (rad)      action.left_hand   (16, 6)
      state.waist                    (3,)  float            action.right_hand  (16, 6)
      annotation.human.coarse_action str                    action.waist       (16, 3)

A leading time axis of one frame (``(1, H, W, 3)``, ``(1, 7)``) is accepted, as GR00T's clients send it; a batch
axis in front of that (``(B, 1, ...)``) marks a batched request, answered with ``(B, 16, d)`` arrays.
:func:`batch_first` turns either form into the B-first batch a policy computes on (``(B, H, W, 3)``, ``(B, d)``,
``[str] * B``).

:data:`ACTION_HORIZON` is the chunk a policy emits per query; how many of its steps the rollout executes is
:data:`gala_exp.contracts.rollout.ACTION_STEPS` (App. C: both 16, executed whole).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gala_exp.contracts.gr1 import BODY_PARTS

__all__ = ["ACTION_HORIZON", "KEY_ALIASES", "LANGUAGE_KEY", "PRIVILEGED_KEY", "VIDEO_KEY", "ObservationError", "batch_first",
           "check_observation", "gr1_modality_config", "split_batch", "stack_actions"]

ACTION_HORIZON = 16  # App. C: a policy answers each query with a chunk of 16 actions
VIDEO_KEY = "video.ego_view"
LANGUAGE_KEY = "annotation.human.coarse_action"
#: ours, not GR00T's: the privileged observation (the embedded env's ``privileged=True``: the can's and the
#: receptacle's centres), what the privileged controls read in closed loop; a dataset's ``ENV_STATE_KEY`` column
PRIVILEGED_KEY = "state.environment"
#: other names GR00T's clients send for our keys: RoboCasa's raw processed camera (GR00T N1.6's rollout client),
#: the sim wrapper's ``task`` for the instruction. Read when the key itself is absent.
KEY_ALIASES: dict[str, tuple[str, ...]] = {VIDEO_KEY: ("video.ego_view_bg_crop_pad_res256_freq20",),
                                          LANGUAGE_KEY: ("task",)}


class ObservationError(ValueError):
    """An observation the policy cannot use: a missing key, a wrong shape or dtype. The server replies with it."""


def gr1_modality_config(parts: Mapping[str, int] | None = None, *, video_keys=(VIDEO_KEY,),
                        language_keys=(LANGUAGE_KEY,), horizon: int = ACTION_HORIZON,
                        state_parts: Mapping[str, int] | None = None) -> dict[str, Any]:
    """GR00T's modality config for the GR-1 layout, as plain dicts (msgpack-safe)::

        {"video": {"modality_keys": [...], "delta_indices": [0]}, "state": {..., "shapes": {"state.waist": [3]}},
         "action": {..., "delta_indices": [0..15], "shapes": {...}}, "language": {...}}

    ``shapes`` is ours (GR00T's ModalityConfig has only the two other fields): what :func:`check_observation`
    checks and what the action arrays' last dimension is.
    """
    parts = dict(BODY_PARTS if parts is None else parts)
    states = dict(parts if state_parts is None else state_parts)  # the observed keys, when not the commanded ones
    return {
        "video": {"modality_keys": list(video_keys), "delta_indices": [0]},
        "state": {"modality_keys": [f"state.{p}" for p in states], "delta_indices": [0],
                  "shapes": {f"state.{p}": [d] for p, d in states.items()}},
        "action": {"modality_keys": [f"action.{p}" for p in parts], "delta_indices": list(range(horizon)),
                   "shapes": {f"action.{p}": [d] for p, d in parts.items()}},
        "language": {"modality_keys": list(language_keys), "delta_indices": [0]},
    }


def _flatten(observation: Mapping[str, Any]) -> dict[str, Any]:
    """GR00T's nested form (``Gr00tPolicy``'s own) -> flat keys: ``{"video": {"ego_view": a}}`` ->
    ``{"video.ego_view": a}``, ``state`` alike; ``{"language": {"annotation.human.coarse_action": [[s]]}}`` keeps
    the language key's own (already full) name. Flat keys pass."""
    out: dict[str, Any] = {}
    for k, v in observation.items():
        if isinstance(v, Mapping) and k == "language":
            out.update(dict(v))
        elif isinstance(v, Mapping) and k in ("video", "state", "annotation"):
            out.update({f"{k}.{kk}": vv for kk, vv in v.items()})
        else:
            out[k] = v
    return out


def _batch_of(key: str, value: Any, frame_ndim: int) -> int | None:
    """None for an unbatched value (frame, or (1, frame)); B for a (B, 1, frame) one."""
    extra = value.ndim - frame_ndim
    if extra == 0 or (extra == 1 and value.shape[0] == 1):
        return None
    if extra == 2 and value.shape[1] == 1:
        return int(value.shape[0])
    raise ObservationError(f"{key}: shape {tuple(value.shape)} is not a frame of {frame_ndim} dims, (1, frame) or "
                           f"(B, 1, frame)")


def check_observation(observation: Mapping[str, Any], modality: Mapping[str, Any]) -> tuple[dict[str, Any], int | None]:
    """Validate an observation against a modality config; returns ``(observation, batch)``.

    ``batch`` is None for one env (every value then reduced to its frame: ``(H, W, 3)``, ``(d,)``, ``str``) or B
    for a batched request (values keep their ``(B, 1, ...)`` shape; :func:`split_batch` cuts it). Extra keys pass
    through. Raises :class:`ObservationError` naming the key for a missing key, a wrong dtype or a wrong shape.
    """
    if not isinstance(observation, Mapping):
        raise ObservationError(f"the observation must be a dict of arrays, got {type(observation).__name__}")
    obs = _flatten(observation)
    for key, aliases in KEY_ALIASES.items():
        if key not in obs:
            alias = next((a for a in aliases if a in obs), None)
            if alias is not None:
                obs[key] = obs[alias]
    batches: dict[str, int | None] = {}
    frame_ndim: dict[str, int] = {}
    for key in modality.get("video", {}).get("modality_keys", []):
        if key not in obs:
            raise ObservationError(f"missing observation key {key!r} (have {sorted(obs)})")
        v = obs[key]
        if not isinstance(v, np.ndarray) or v.dtype != np.uint8:
            raise ObservationError(f"{key}: expected a uint8 array (H, W, 3), got "
                                   f"{getattr(v, 'dtype', type(v).__name__)}")
        if v.ndim < 3 or v.shape[-1] != 3:
            raise ObservationError(f"{key}: expected (H, W, 3) RGB frames, got shape {tuple(v.shape)}")
        batches[key], frame_ndim[key] = _batch_of(key, v, 3), 3
    state = modality.get("state", {})
    for key in state.get("modality_keys", []):
        if key not in obs:
            raise ObservationError(f"missing observation key {key!r} (have {sorted(obs)})")
        v = obs[key]
        if not isinstance(v, np.ndarray) or v.dtype.kind != "f":
            raise ObservationError(f"{key}: expected a float array, got {getattr(v, 'dtype', type(v).__name__)}")
        want = state.get("shapes", {}).get(key)
        if v.ndim < 1 or (want is not None and list(v.shape[-len(want):]) != list(want)):
            raise ObservationError(f"{key}: expected shape (..., {', '.join(map(str, want or ['d']))}), got "
                                   f"{tuple(v.shape)}")
        if not np.all(np.isfinite(v)):
            raise ObservationError(f"{key}: non-finite values")
        frame_ndim[key] = len(want) if want else 1
        batches[key] = _batch_of(key, v, frame_ndim[key])
    for key in modality.get("language", {}).get("modality_keys", []):
        if key not in obs:
            raise ObservationError(f"missing observation key {key!r} (have {sorted(obs)})")
        v = obs[key]
        if isinstance(v, str):
            batches[key] = None
        elif isinstance(v, (list, tuple, np.ndarray)) and all(isinstance(s, str) for s in np.asarray(v).ravel()):
            flat = [str(s) for s in np.asarray(v).ravel()]
            obs[key] = flat
            batches[key] = None if len(flat) == 1 else len(flat)
        else:
            raise ObservationError(f"{key}: expected a string (or one per env), got {type(v).__name__}")
    found = {b for b in batches.values() if b is not None}
    batch = found.pop() if len(found) == 1 else None
    # a one-string language value fits a batch of 1 as well as an unbatched request
    if len(found) > 1 or (batch is not None and any(
            b is None and not (batch == 1 and isinstance(obs[k], (str, list))) for k, b in batches.items())):
        raise ObservationError(f"observation keys disagree on the batch size: {batches}")
    if batch is not None:
        for k in batches:
            if isinstance(obs[k], str):
                obs[k] = [obs[k]]
    if batch is None:  # reduce every checked value to its frame
        for key in batches:
            v = obs[key]
            if isinstance(v, list):
                obs[key] = v[0]
            elif isinstance(v, np.ndarray):
                obs[key] = v.reshape(v.shape[v.ndim - frame_ndim[key]:])
    return obs, batch


def split_batch(observation: Mapping[str, Any], batch: int, modality: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A checked batched observation -> ``batch`` unbatched ones (frames, vectors, strings)."""
    keys = [k for m in ("video", "state", "language") for k in modality.get(m, {}).get("modality_keys", [])]
    out = []
    for b in range(batch):
        one = {}
        for k, v in observation.items():
            if k in keys and isinstance(v, np.ndarray):
                one[k] = v[b, -1]
            elif k in keys and isinstance(v, list):
                one[k] = v[b]
            else:
                one[k] = v
        out.append(one)
    return out


def stack_actions(actions: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Per-env ``(16, d)`` chunks -> ``(B, 16, d)``."""
    return {k: np.stack([a[k] for a in actions]) for k in actions[0]}


def batch_first(observation: Mapping[str, Any], batch: int | None, modality: Mapping[str, Any]) -> dict[str, Any]:
    """A checked observation (:func:`check_observation`'s ``(observation, batch)``) -> the B-first batch: frames
    ``(B, H, W, 3)``, states ``(B, d)``, instructions ``[str] * B`` for the keys of ``modality`` that are present
    (one env: B = 1); other keys pass through."""
    keys = [k for m in ("video", "state", "language") for k in modality.get(m, {}).get("modality_keys", [])]
    out = dict(observation)
    for k in keys:
        if k not in out:
            continue
        v = out[k]
        if batch is None:
            out[k] = [v] if isinstance(v, str) else (list(v) if isinstance(v, list) else np.asarray(v)[None])
        elif isinstance(v, np.ndarray):
            out[k] = v[:, -1]
    return out
