"""A trained stage-2 VLA as a :class:`~gala_exp.policies.base.BasePolicy`: GR00T's observation dict in, absolute
joint-target chunks out, so the in-process evaluator and the policy server run it like any other policy.

::

    obs: video.ego_view (H, W, 3) | (1, H, W, 3) | (B, 1, H, W, 3) uint8, state.<part> (d,) | (1, d) | (B, 1, d),
         annotation.human.coarse_action str | [str] * B     -> the B-first batch (BasePolicy.get_action)
      -> ego view through the GR-1 transform (evaluation: centred crop), state per key as [sin, cos] (the keys and
         their order from the checkpoint's metadata), the instruction after its "prefix:"
      -> VLAModule.predict_action (num_steps Euler steps from noise_scale x noise seeded per episode and query)
      -> de-normalised with the checkpoint's statistics (+ the current joints where the model was trained on
         relative chunks) -> {"action.<part>": (16, d)} (or (B, 16, d))

The statistics, the state keys and the embodiment slot come from the model's ``metadata`` (what the stage-2
datamodule fitted and the checkpoint carries), never from the evaluation data.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gala_exp.processors.stage2 import (ActionNormalizer, GR1VideoTransform, actions_follow_state, encode_state,
                                        instruction_text)
from gala_exp.contracts.gr00t import LANGUAGE_KEY, VIDEO_KEY, ObservationError, gr1_modality_config
from gala_exp.models.vla.action_head import check_noise_scale
from gala_exp.policies.base import BasePolicy

__all__ = ["VLAPolicy", "load_vla_module"]


def load_vla_module(ckpt_path: str | os.PathLike, config: str | os.PathLike | None = None, *,
                    weights: str = "state_dict"):
    """A VLAModule, in eval mode, from ``zoo:<name>`` (a zoo entry, hash-checked), a directory in the released
    layout (``config.json`` + safetensors + ``experiment_cfg/metadata.json``: :meth:`VLAModule.from_pretrained`),
    or a Lightning checkpoint of ``experiment=stage2``, rebuilt from its run's composed config
    (``<run>/.hydra/config.yaml`` above the checkpoint, or ``config``) and loaded strictly: its ``weights``
    (``state_dict``, the averaged weights of a run with ``callbacks.ema``, or ``current_model_state``, the raw ones:
    :func:`~gala_exp.models.factory.load_checkpoint`)."""
    from omegaconf import OmegaConf

    from gala_exp.sources import ZOO_PREFIX, run_config_of
    from gala_exp.models.factory import load_checkpoint

    text = str(ckpt_path)
    if text.startswith(ZOO_PREFIX):
        from gala_exp import zoo

        name = text[len(ZOO_PREFIX):]
        module = zoo.load(name)
        if not hasattr(module, "predict_action"):
            raise TypeError(f"zoo entry {name!r} is a {type(module).__name__}, not a stage-2 VLA")
        return module.eval()
    ckpt = Path(ckpt_path)
    if ckpt.is_dir():
        from gala_exp.models.vla.module import VLAModule

        return VLAModule.from_pretrained(ckpt)
    if not ckpt.is_file():
        raise FileNotFoundError(f"no checkpoint at {ckpt}")
    if config is None:
        try:
            config = run_config_of(ckpt)
        except FileNotFoundError as exc:
            raise FileNotFoundError(f"no run config for {ckpt}: pass the run's .hydra/config.yaml "
                                    "(policy.config)") from exc
    if not Path(config).is_file():
        raise FileNotFoundError(f"no run config at {config}")
    model_cfg = OmegaConf.load(config).model
    if "code_cache" in model_cfg:  # a training-time cache (its path may name the run's Hydra output dir, which
        model_cfg.code_cache = None  # resolves only inside that run): a policy needs no bridge targets
    return load_checkpoint(ckpt, model_cfg, weights=weights)  # strict; + the statistics (on_load_checkpoint)


def describe_source(source: str | os.PathLike | None) -> dict[str, Any]:
    """``{"source", "sha256"}`` of a VLA source: a zoo entry's weights digest (from its card), a checkpoint file's
    sha256, or no digest (a released-layout directory, an in-memory module)."""
    out: dict[str, Any] = {"source": None if source is None else str(source)}
    if source is None:
        return out
    from gala_exp.sources import ZOO_PREFIX
    from gala_exp.zoo.store import card, file_sha256

    text = str(source)
    if text.startswith(ZOO_PREFIX):
        out["sha256"] = card(text[len(ZOO_PREFIX):]).weights.sha256
    elif Path(text).is_file():
        out["sha256"] = file_sha256(text)
    return out


def vla_identity(source: str | os.PathLike | None, *, seed: int, **extra: Any) -> dict[str, Any]:
    """What an evaluation of a VLAPolicy records as the policy evaluated (``eval_config.json``): the class, the
    source and its digest (:func:`describe_source`), the noise seed, and ``extra`` (the Euler steps, the slot)."""
    return {"class": f"{__name__}.VLAPolicy", **describe_source(source), "seed": int(seed), **extra}


class VLAPolicy(BasePolicy):
    """Serve a stage-2 VLAModule (module docstring).

    Args:
        module: a VLAModule, or where to load one (:func:`load_vla_module`): ``zoo:<name>``, a released-layout
            directory or a Lightning checkpoint.
        embodiment: which entry of the model's metadata (its statistics and head slot) to act as.
        num_steps: Euler steps (None: the head's own, 4).
        noise_scale: the initial noise's scale (None: the head's ``inference_noise_scale``, which the model's
            config carries; 1 samples the learned chunk distribution as the released code does; below 1 samples
            nearer its centre, a *reading*; 0 integrates from x_0 = 0, one chunk per observation). The keyed draws
            are scaled, so every scale sees the same noise directions.
        seed: the noise seed; each query's noise is keyed by (it, the episode's seed, the query's index).
        weights: which weights of a Lightning checkpoint: ``state_dict`` (the averaged ones, when trained with
            ``callbacks.ema``) or ``current_model_state`` (the raw ones).
    """

    def __init__(self, module: Any, *, embodiment: str = "gr1_fourier", num_steps: int | None = None,
                 seed: int = 0, config: str | None = None, weights: str = "state_dict",
                 noise_scale: float | None = None) -> None:
        if noise_scale is not None:
            noise_scale = check_noise_scale(noise_scale, "noise_scale")
        if num_steps is not None and int(num_steps) < 1:
            raise ValueError(f"num_steps must be >= 1 (or None for the head's own), got {num_steps}")
        self.source = str(module) if isinstance(module, (str, os.PathLike)) else None
        self.weights = weights
        if isinstance(module, (str, os.PathLike)):
            module = load_vla_module(module, config, weights=weights)
        self.module = module.eval()
        meta = dict(getattr(module.model, "metadata", None) or {})
        if embodiment not in meta:
            raise ValueError(f"the model's metadata has no statistics for {embodiment!r} (it has {sorted(meta)}): "
                             "was it trained by experiment=stage2 (whose datamodule fits them)?")
        m = meta[embodiment]
        self.normalizer = ActionNormalizer.from_dict(m["action"])
        self.state_keys = [(str(k), int(d)) for k, d in m["state_keys"]]
        self.slot = int(m["embodiment_id"])
        self.relative = bool(m.get("relative_actions", False))
        if self.relative and not actions_follow_state(self.state_keys, self.normalizer.keys):
            raise ValueError(f"relative chunks need the state to start with the action keys {self.normalizer.keys}, "
                             f"the metadata's state keys are {self.state_keys}")
        self.video = GR1VideoTransform(**m.get("video", {}))  # training's crop and size (older checkpoints: 224)
        self.num_steps, self.seed = num_steps, int(seed)
        head = getattr(module.model, "action_head", None)
        if head is None:
            raise ValueError(f"{type(module).__name__}.model has no action_head: VLAPolicy serves a stage-2 VLA")
        ref = next(head.parameters())
        self.noise_scale = float(getattr(head, "inference_noise_scale", 1.0)) if noise_scale is None else noise_scale
        self._noise_shape = (int(head.action_horizon), int(head.action_dim))
        self._noise_to = (ref.device, ref.dtype)
        self._modality = gr1_modality_config({k: d for k, d in self.normalizer.keys},
                                             state_parts=dict(self.state_keys))

    def get_modality_config(self) -> dict[str, Any]:
        return self._modality

    def describe(self) -> dict[str, Any]:
        """For the records: the model's source and its digest (a zoo entry's weights, a checkpoint file's bytes),
        the noise seed, the Euler steps and the embodiment acted as."""
        return vla_identity(self.source, seed=self.seed, num_steps=self.num_steps, embodiment_id=self.slot,
                            weights=self.weights, noise_scale=self.noise_scale)

    def noise(self) -> torch.Tensor:
        """(B, 16, A) initial noise of the current call, each env's from its query's own seed (keyed randomness,
        :mod:`gala_exp.policies.base`): the same in process and served, whatever interleaves."""
        return self.noise_scale * torch.stack([torch.randn(self._noise_shape,
                                                           generator=torch.Generator().manual_seed(s))
                                               for s in self.query_seeds()])  # x 1.0 is exact

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        frames = np.asarray(batch[VIDEO_KEY])
        if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
            raise ObservationError(f"{VIDEO_KEY}: need uint8 (H, W, 3), got {frames.dtype} {frames.shape[1:]}")
        states = np.concatenate([np.asarray(batch[f"state.{k}"], dtype=np.float64).reshape(size, -1)
                                 for k, _ in self.state_keys], axis=1)
        texts = [instruction_text(t) for t in batch.get(LANGUAGE_KEY, [""] * size)]
        image = torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
        x = self.video(image, train=False)
        image = (x * 255).round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous()
        state, state_mask = encode_state(torch.from_numpy(states), None, self.state_keys)
        batch_in = {"image": image, "language": texts, "state": state, "state_mask": state_mask,
                    "embodiment_id": torch.full((size,), self.slot, dtype=torch.long)}
        with torch.no_grad():
            z = self.module.predict_action(batch_in, noise=self.noise().to(*self._noise_to),
                                           num_steps=self.num_steps)
        chunk = self.normalizer.denormalize(z.cpu())
        if self.relative:  # offsets from the current joints of each commanded part (the metadata says so)
            chunk = chunk.double() + torch.from_numpy(states[:, :self.normalizer.dim])[:, None, :]
        parts = self.normalizer.split(chunk)
        out = {f"action.{k}": v.numpy().astype(np.float32) for k, v in parts.items()}
        if not all(np.isfinite(v).all() for v in out.values()):
            raise FloatingPointError("the VLA produced a non-finite action")
        return out
