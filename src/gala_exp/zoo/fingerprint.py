"""A zoo entry's fingerprint: a few stored inputs and the model's outputs on them (LeRobot's backward-compatibility
artifacts), re-measured in the default test suite in about a second per entry.

::

    zoo/<name>.fingerprint.safetensors   (its sha256 and size in the card's ``fingerprint`` block)
      input/<key>       a tiny Batch (docs/design.md §3, gala_exp.batch), e.g. 4 validation pairs, one per source
      output/<key>      what the model computes on it, deterministically (eval mode, codebooks not updated):
                          encode/*          LatentActionModule.encode: post-quantisation latents, code indices, masks
                          codebook/<m>.<i>  pre-quantisation latents: the i-th input of codebook module <m> in
                                            the loss pass (+ ``/indices``, the codes they get)
                          decode/*          decoder predictions (visual features, clouds / keypoints / joints)
                          loss/*            the eval-mode loss terms and their weighted total
      margin/<key>      for every code-index output: distance to the second-nearest code minus distance to the
                        nearest, per latent (inf where masked out)

Inputs are stored, never rebuilt (rendering and video decoding differ across machines by about 1%, see the slow
``test_card_metrics_reproduce``); the outputs of one forward pass differ only by float rounding (kernels, thread
count), which :data:`RTOL` / :data:`ATOL` cover, relative to each output tensor's scale. Code indices compare
exactly: :func:`make` keeps only samples whose every valid latent is at least :data:`MIN_MARGIN` closer to its
nearest code than to the next one, a gap rounding cannot cross, so an index that changes means the model changed
(the message gives the stored margin).

Plain torch: this module imports no data, task or evaluator code. The batch comes from the caller
(``gala_exp.tasks.publish`` builds it from the card's data config).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor

__all__ = ["ATOL", "FINGERPRINT_FORMAT", "MIN_MARGIN", "RTOL", "VLA_INPUTS", "VLA_SAMPLES", "FingerprintMismatchError",
           "compare", "deviations", "fingerprintable", "is_vla", "load_file", "make", "measure", "save_file"]

#: Layout of the fingerprint file (``format`` in its metadata).
FINGERPRINT_FORMAT = 1
#: Float outputs, per output tensor: max |measured - stored| <= ATOL + RTOL * max |stored|. Relative to the
#: tensor's scale, not elementwise: rounding error grows with the size of the summed terms, so an element that
#: cancels to near zero carries the absolute error of its neighbours (elementwise, some differ by 0.3% relative).
#: Measured on the five mini entries across ATen CPU kernels (ATEN_CPU_CAPABILITY=default vs avx2) and 1 vs 2
#: threads: at most 5.4e-6 of the tensor's scale (3.5e-5 absolute, gala.mini's pre-quantisation latents), so RTOL
#: leaves 18x headroom; a parameter tensor nudged by 1e-3 moves some output by far more (zoo/README.md).
RTOL = 1e-4
ATOL = 1e-6
#: Smallest gap (Euclidean, in the codebook's lookup space) between nearest and second-nearest code that a stored
#: sample may have; rounding moves distances by ~1e-6.
MIN_MARGIN = 1e-3

INPUT, OUTPUT, MARGIN = "input/", "output/", "margin/"


class FingerprintMismatchError(AssertionError):
    """The model's outputs on the stored inputs are not the stored ones (names every differing output key)."""


# ---------------------------------------------------------------------------------------------------- measuring
def _codebooks(model: torch.nn.Module) -> list[tuple[str, torch.nn.Module]]:
    """The model's vector quantisers (``gala_exp.models.components.quantizer.VectorQuantizer``, recognised by
    their lookup API: the zoo imports no model code but the factory)."""
    return [(n, m) for n, m in model.named_modules()
            if all(callable(getattr(m, a, None)) for a in ("project", "codes")) and hasattr(m, "num_codes")]


@torch.no_grad()
def _margin(cb: torch.nn.Module, z: Tensor, mask: Tensor | None) -> Tensor:
    """Per latent of ``z`` (lead shape): d(second-nearest code) - d(nearest), as the codebook measures them."""
    flat = cb.project(z.reshape(-1, cb.dim).float())
    d = torch.cdist(flat, cb.codes(), compute_mode="donot_use_mm_for_euclid_dist")
    two = d.topk(2, dim=1, largest=False).values if d.shape[1] > 1 else torch.full_like(d[:, :1], math.inf).repeat(1, 2)
    margin = two[:, 1] - two[:, 0]
    if mask is not None:
        margin = torch.where(mask.reshape(-1), margin, torch.full_like(margin, math.inf))
    return margin.reshape(z.shape[:-1])


def is_vla(model: torch.nn.Module) -> bool:
    """A stage-2 ``VLAModule`` (``predict_action`` + ``backbone_inputs``)."""
    return hasattr(model, "predict_action") and hasattr(model, "backbone_inputs")


def fingerprintable(model: torch.nn.Module) -> bool:
    """Whether :func:`measure` knows ``model``: a stage-1 ``LatentActionModule`` (``encode`` + a geometry variant)
    or a stage-2 ``VLAModule``."""
    return is_vla(model) or (hasattr(model, "encode") and hasattr(model, "geometry") and hasattr(model, "loss_weights"))


#: What a VLA fingerprint stores as inputs: the token ids (the chat prompt with the image-pad run and the bridge
#: tokens), the transformed uint8 image (224 x 224; the image processor's normalisation and patching are exact
#: float ops, and patches would take 8x the bytes), the encoded state, the head slot and the Euler start noise.
VLA_INPUTS = ("input_ids", "attention_mask", "image", "state", "state_mask", "embodiment_id", "noise")
#: Samples in a VLA fingerprint (each image is 150 KB).
VLA_SAMPLES = 2


@torch.no_grad()
def _measure_vla(model: torch.nn.Module, batch: Mapping[str, Any]) -> dict[str, Tensor]:
    """A VLA's outputs on stored inputs (:data:`VLA_INPUTS`): the action context and its mask, the bridge logits
    per stream, and the actions of the full Euler inference from the stored noise (deterministic, eval mode)."""
    missing = [k for k in VLA_INPUTS if k not in batch]
    if missing:
        raise KeyError(f"fingerprint: a VLA fingerprint's inputs lack {missing}")
    model.eval()
    m = model.model
    pixel_values, grid = m.backbone.process_images(batch["image"])
    actions, enc = m.infer({"input_ids": batch["input_ids"], "attention_mask": batch["attention_mask"],
                            "pixel_values": pixel_values, "image_grid_thw": grid}, state=batch["state"],
                           state_mask=batch["state_mask"], embodiment_id=batch["embodiment_id"], noise=batch["noise"])
    out = {"vla/context": enc["context"].float().clone(), "vla/context_mask": enc["context_mask"].clone(),
           "vla/actions": actions.float().clone()}
    for name, lg in m.bridge_ce_predictors.logits(enc["bridge_hidden"]).items():
        out[f"vla/bridge_logits/{name}"] = lg.float().clone()
    return out


@torch.no_grad()
def measure(model: torch.nn.Module, batch: Mapping[str, Any]) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
    """(outputs, margins) of a stage-1 ``LatentActionModule`` on ``batch``: eval mode, codebooks not updated, no
    randomness (module docstring for the keys). ``margins``: one per codebook call's indices
    (``codebook/<m>.<i>/indices``), shaped like them."""
    if not fingerprintable(model):
        raise TypeError(f"fingerprint: {type(model).__name__} is not a stage-1 LatentActionModule (encode + geometry)"
                        " nor a stage-2 VLAModule")
    if is_vla(model):
        return _measure_vla(model, batch), {}
    model.eval()
    outputs: dict[str, Tensor] = {f"encode/{k}": v.clone() for k, v in model.encode(batch).items()}
    margins: dict[str, Tensor] = {}
    calls: dict[str, int] = {}

    def hook(name: str):
        def fn(module, args, kwargs, out):
            z = args[0]
            mask = args[1] if len(args) > 1 else kwargs.get("mask")
            i = calls[name] = calls.get(name, -1) + 1
            key = f"codebook/{name}.{i}"
            outputs[key] = z.detach().float().clone()
            outputs[f"{key}/indices"] = out.indices.clone()
            margins[f"{key}/indices"] = _margin(module, z, mask)
        return fn

    g = model.geometry
    handles = [m.register_forward_hook(hook(n), with_kwargs=True) for n, m in _codebooks(model)]
    try:  # the loss pass; its forward rows are encode's pass again, so its margins cover encode's indices too
        out = g.run(model, batch, update=False, backward=model.loss_weights["backward"] != 0.0, decode=True)
        total, terms, _ = g.losses(model, out)
    finally:
        for h in handles:
            h.remove()
    outputs["loss/total"] = total.detach().float()
    for k, v in terms.items():
        outputs[f"loss/{k}"] = v.detach().float()
    for name in ("visual", "geometric"):
        branch = getattr(out, name, None) if not hasattr(out, "recon") else None
        if branch is not None and branch.pred is not None:
            outputs[f"decode/{name}"] = branch.pred.detach().float()
    if hasattr(out, "recon"):  # OPFA: the reconstruction of every frame's clouds
        outputs["decode/geometric"] = out.recon.detach().float()
    return outputs, margins


def _sample_margin(margins: Mapping[str, Tensor], size: int) -> Tensor:
    """(size,) smallest margin of each sample over every latent (rows beyond ``size`` are the time-reversed pairs
    of the same samples: row r belongs to sample r % size)."""
    best = torch.full((size,), math.inf)
    for m in margins.values():
        rows = m.reshape(m.shape[0], -1).min(dim=1).values if m.numel() else torch.full((m.shape[0],), math.inf)
        for r in range(rows.shape[0]):
            best[r % size] = torch.minimum(best[r % size], rows[r])
    return best


def _take(batch: Mapping[str, Any], index: list[int]) -> dict[str, Any]:
    size = next(v.shape[0] for v in batch.values() if isinstance(v, Tensor))
    out = {}
    for k, v in batch.items():
        if isinstance(v, Tensor) and v.ndim and v.shape[0] == size:
            out[k] = v[index].clone().contiguous()
        elif isinstance(v, (list, tuple)) and len(v) == size:
            out[k] = [v[i] for i in index]
    return out


def make(model: torch.nn.Module, pool: Mapping[str, Any], *, samples: int = 4,
         min_margin: float = MIN_MARGIN) -> tuple[dict[str, Tensor], dict[str, str]]:
    """The fingerprint tensors and metadata for ``model``: ``samples`` pairs of the batch ``pool`` (one per source
    first, in pool order, then the next ones) whose every code is at least ``min_margin`` clear of the next code;
    then the model's outputs on exactly those stored pairs. ValueError if the pool has too few clear samples."""
    model.eval()
    pool = {k: (v.cpu() if isinstance(v, Tensor) else v) for k, v in pool.items()}
    if is_vla(model):
        return _make_vla(model, pool, samples=samples)
    _, margins = measure(model, pool)
    size = next(v.shape[0] for v in pool.values() if isinstance(v, Tensor))
    clear = [i for i, m in enumerate(_sample_margin(margins, size).tolist()) if m >= min_margin]
    if len(clear) < samples:
        raise ValueError(f"fingerprint: only {len(clear)} of {size} pool samples have every code at least "
                         f"{min_margin} clear of the next one; {samples} are needed (give a larger pool)")
    chosen: list[int] = []
    if isinstance(pool.get("dataset"), Tensor):
        seen: set[int] = set()
        for i in clear:
            d = int(pool["dataset"][i])
            if d not in seen:
                seen.add(d)
                chosen.append(i)
    chosen = (chosen + [i for i in clear if i not in chosen])[:samples]
    chosen.sort()
    inputs = _take(pool, chosen)
    outputs, margins = measure(model, inputs)  # on the stored inputs themselves: what a check will re-measure
    low = {k: float(v.min()) for k, v in margins.items() if v.numel() and float(v.min()) < min_margin}
    if low:
        raise ValueError(f"fingerprint: code margins below {min_margin} on the chosen samples: {low}")
    tensors = {INPUT + k: v for k, v in inputs.items() if isinstance(v, Tensor)}
    tensors.update({OUTPUT + k: v.contiguous() for k, v in outputs.items()})
    tensors.update({MARGIN + k: v.contiguous() for k, v in margins.items()})
    meta = {"format": str(FINGERPRINT_FORMAT), "samples": str(len(chosen)),
            "language": json.dumps(inputs.get("language", [])), "torch": torch.__version__,
            "rtol": repr(RTOL), "atol": repr(ATOL), "min_margin": repr(min_margin)}
    return tensors, meta


def _make_vla(model: torch.nn.Module, pool: Mapping[str, Any], *, samples: int) -> tuple[dict[str, Tensor],
                                                                                         dict[str, str]]:
    """A VLA's fingerprint: the first ``samples`` (at most :data:`VLA_SAMPLES`) of a stage-2 batch (the validation
    order mixes tasks): token ids (tokenised once, stored), the uint8 image, the state, fixed noise."""
    samples = min(samples, VLA_SAMPLES)
    size = next(v.shape[0] for v in pool.values() if isinstance(v, Tensor))
    if size < samples:
        raise ValueError(f"fingerprint: the pool has {size} samples, {samples} are needed")
    sub = _take(pool, list(range(samples)))
    built = model.backbone_inputs(sub)
    inputs = {"input_ids": built["input_ids"].cpu(), "attention_mask": built["attention_mask"].cpu(),
              "image": sub["image"].contiguous()}
    head = model.model.action_head
    inputs.update(state=sub["state"], state_mask=sub["state_mask"].bool(), embodiment_id=sub["embodiment_id"].long(),
                  noise=torch.randn(samples, head.action_horizon, head.action_dim,
                                    generator=torch.Generator().manual_seed(0)))
    outputs = _measure_vla(model, inputs)
    tensors = {INPUT + k: v for k, v in inputs.items()}
    tensors.update({OUTPUT + k: v.contiguous() for k, v in outputs.items()})
    meta = {"format": str(FINGERPRINT_FORMAT), "samples": str(samples), "language": json.dumps(sub.get("language", [])),
            "torch": torch.__version__, "rtol": repr(RTOL), "atol": repr(ATOL), "min_margin": repr(MIN_MARGIN)}
    return tensors, meta


# ---------------------------------------------------------------------------------------------------- files
def save_file(tensors: Mapping[str, Tensor], path: Path, metadata: Mapping[str, str]) -> None:
    from safetensors.torch import save_file as save

    save({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(path), metadata=dict(metadata))


def load_file(data: bytes) -> tuple[dict[str, Tensor], dict[str, Tensor], dict[str, Tensor], dict[str, str]]:
    """Bytes of a fingerprint file -> (inputs as a batch, outputs, margins, metadata)."""
    from safetensors.torch import load as load_bytes

    tensors = load_bytes(data)
    n = int.from_bytes(data[:8], "little")
    meta = json.loads(data[8:8 + n]).get("__metadata__", {}) or {}
    inputs: dict[str, Any] = {k[len(INPUT):]: v for k, v in tensors.items() if k.startswith(INPUT)}
    if "language" in meta:
        inputs["language"] = json.loads(meta["language"])
    outputs = {k[len(OUTPUT):]: v for k, v in tensors.items() if k.startswith(OUTPUT)}
    margins = {k[len(MARGIN):]: v for k, v in tensors.items() if k.startswith(MARGIN)}
    return inputs, outputs, margins, meta


# ---------------------------------------------------------------------------------------------------- comparing
def _where(t: Tensor) -> tuple[int, ...]:
    return tuple(int(i) for i in torch.unravel_index(t.argmax(), t.shape)) if t.ndim else ()


def compare(stored: Mapping[str, Tensor], measured: Mapping[str, Tensor], *, rtol: float = RTOL, atol: float = ATOL,
            margins: Mapping[str, Tensor] | None = None) -> list[str]:
    """One line per output key that differs: missing or extra keys, shape or dtype, integer / bool values not
    equal (code indices: with the stored margin at the first difference), float values whose largest deviation
    exceeds ``atol + rtol * max |stored|`` (:data:`RTOL`; with the deviation and where)."""
    margins = margins or {}
    bad = [f"{k}: stored but not produced by the model" for k in sorted(set(stored) - set(measured))]
    bad += [f"{k}: produced by the model but not stored" for k in sorted(set(measured) - set(stored))]
    for k in sorted(set(stored) & set(measured)):
        s, m = stored[k], measured[k].detach().cpu()
        if s.shape != m.shape or s.dtype != m.dtype:
            bad.append(f"{k}: stored {s.dtype} {tuple(s.shape)}, measured {m.dtype} {tuple(m.shape)}")
            continue
        if not (s.is_floating_point() or s.is_complex()):
            diff = s != m
            if bool(diff.any()):
                at = _where(diff.to(torch.uint8))
                extra = ""
                if k in margins:
                    extra = f"; stored code margin there {float(margins[k][at]):.3g} (>= the {MIN_MARGIN} a " \
                            "fingerprint requires: not a rounding tie)"
                bad.append(f"{k}: {int(diff.sum())} of {s.numel()} values differ, first at {at}: stored "
                           f"{s[at].item()}, measured {m[at].item()}{extra}")
            continue
        if not s.numel():
            continue
        s64, m64 = s.double(), m.double()
        finite = torch.isfinite(s64)
        scale = float(s64[finite].abs().max()) if bool(finite.any()) else 0.0
        tol = atol + rtol * scale
        same = (m64 == s64) | (m64.isnan() & s64.isnan())  # equal infinities and NaNs count as equal
        dev = torch.where(same, torch.zeros_like(s64), (m64 - s64).abs()).nan_to_num(nan=math.inf)
        if bool((dev > tol).any()):
            at = _where(dev)
            bad.append(f"{k}: {int((dev > tol).sum())} of {s.numel()} values off by more than {tol:.3g} (atol "
                       f"{atol} + rtol {rtol} x max |stored| {scale:.3g}); largest |deviation| {float(dev.max()):.3g} "
                       f"at {at}: stored {s64[at].item():.6g}, measured {m64[at].item():.6g}")
    return bad


def deviations(stored: Mapping[str, Tensor], measured: Mapping[str, Tensor]) -> dict[str, tuple[float, float]]:
    """Per float key: (max |deviation|, max |deviation| / max |stored|): what :data:`RTOL` is chosen from."""
    out = {}
    for k in sorted(set(stored) & set(measured)):
        s, m = stored[k], measured[k].detach().cpu()
        if s.is_floating_point() and s.shape == m.shape and s.numel():
            dev = float((m.double() - s.double()).abs().max())
            out[k] = (dev, dev / max(float(s.double().abs().max()), 1e-12))
    return out

