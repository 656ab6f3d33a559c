"""Offline evaluation of a stage-2 VLA (App. E-b's denoised validation, over a whole split): the 4-step inference
against the ground-truth chunks, beside the baselines that say whether it learned anything, and a picture.

::

    python run.py experiment=eval evaluator=vla_offline ckpt_path=<stage-2 run>/checkpoints/last.ckpt data=sim_demos
    python run.py experiment=eval evaluator=vla_offline zoo=gala_vla.mini data=sim_demos

    cfg.data (stage 2) ── the model's own normalisation statistics (never refitted on the evaluated data) ──►
      val batches ── predict_action (Euler, noise seeded per batch) ──► normalised chunk vs ground truth
        ──► denoised_action_mse | baseline_mean_action_mse (predict 0 = the training mean) |
            baseline_copy_state_mse (hold the current joints) | per action key, in radians: action_rmse_rad/<key>
        ──► bridge_accuracy | bridge_majority_accuracy | bridge_chance_accuracy (the frozen stage-1 codes)
        ──► action_chunks.png: predicted vs ground-truth chunks of a few samples, de-normalised

A model that learned nothing draws chunks from the marginal: its error is about twice the mean-action baseline's.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from gala_exp.contracts.gr1 import RELEASED_ORDER
from gala_exp.models.vla.bridge import CodeHistogram

log = logging.getLogger(__name__)

#: the action keys drawn in action_chunks.png by default: four of the five, one row each
FIGURE_KEYS = tuple(k for k in RELEASED_ORDER if k != "left_hand")

__all__ = ["VLAOfflineEvaluator", "plot_action_chunks"]


class VLAOfflineEvaluator:
    """``(model, cfg, source) -> metrics`` on ``cfg.data``'s ``split`` (module docstring).

    Args:
        split: ``val`` (the stage-2 datamodule's validation episodes).
        max_batches: None = the whole split.
        num_steps: Euler steps (None: the head's own, 4).
        seed: the noise seed (batch i draws from ``seed + i``: the same noise for every model).
        figure_samples: samples drawn in ``action_chunks.png`` (0: no picture); figure_keys: the action keys drawn
            (one joint each: the one that moves most in the drawn samples; None: :data:`FIGURE_KEYS`).
    """

    name = "vla_offline"

    def __init__(self, split: str = "val", max_batches: int | None = None, num_steps: int | None = None,
                 seed: int = 10_000, figure_samples: int = 4,
                 figure_keys: tuple[str, ...] | None = None) -> None:
        if split not in ("val", "test"):
            raise ValueError(f"vla_offline: split must be 'val' or 'test', got {split!r}")
        self.split, self.max_batches, self.num_steps = split, max_batches, num_steps
        self.seed, self.figure_samples, self.figure_keys = int(seed), int(figure_samples), tuple(
            FIGURE_KEYS if figure_keys is None else figure_keys)

    @property
    def protocol(self) -> str:
        steps = self.num_steps or "the head's"
        return (f"gala_exp.eval.vla_offline: {steps} Euler steps from the head's x_0 (its inference_noise_scale "
                f"x noise seeded {self.seed}+batch) over the {self.split} split"
                + (f" (first {self.max_batches} batches)" if self.max_batches else "")
                + "; MSE in normalised action units over the valid entries; the model's own statistics")

    def _datamodule(self, model: torch.nn.Module, cfg: Any):
        import hydra
        from omegaconf import OmegaConf

        if cfg.get("data") is None or str(cfg.data.get("stage", "")) != "stage2":
            raise ValueError("vla_offline needs a stage-2 data config (data.stage: stage2), e.g. data=sim_demos")
        node = OmegaConf.merge(cfg.data, {"num_workers": 0, "persistent_workers": False, "pin_memory": False})
        dm = hydra.utils.instantiate(node)
        meta = getattr(getattr(model, "model", None), "metadata", None)
        if not meta:
            raise ValueError("vla_offline: the model carries no normalisation statistics (model.metadata); it was "
                             "not trained by a stage-2 run")
        dm.load_stage2_metadata(meta)
        dm.setup("validate")
        return dm

    @torch.no_grad()
    def __call__(self, model: torch.nn.Module, cfg: Any, source: Any = None) -> dict[str, float]:
        if not hasattr(model, "predict_action"):
            raise TypeError(f"vla_offline evaluates a stage-2 VLAModule, got {type(model).__name__} (a stage-1 "
                            "model? use evaluator=recon or motion_probe)")
        model.eval()
        dm = self._datamodule(model, cfg)
        model.attach_code_lookup(dm, cache=False)  # no latent actions: no batch needs the stage-1 view
        loader = dm.val_dataloader() if self.split == "val" else dm.test_dataloader()
        dm.stage2_metadata()  # builds the batcher with the model's statistics (load_stage2_metadata above)
        norm = dm.stage2_batcher.normalizer
        sums = {"pred": 0.0, "mean": 0.0, "copy": 0.0}
        per_key = {k: 0.0 for k, _ in norm.keys}
        per_key_n = {k: 0 for k, _ in norm.keys}
        n_entries = n_copy = 0
        hits = codes_n = 0
        with_bridge = getattr(model, "bridge_targets", None) is not None
        hist = CodeHistogram(model.spec) if with_bridge else None
        shown: list[dict[str, torch.Tensor]] = []
        for i, raw in enumerate(loader):
            if self.max_batches is not None and i >= self.max_batches:
                break
            b = dm.make_geometry(raw, train=False)
            m = b["action_mask"] & b["has_action"][:, None, None]
            g = torch.Generator().manual_seed(self.seed + i)
            # one backbone pass for the actions and the bridge (VLAModule.predict_action's inputs)
            pred, enc = model.model.infer(model.backbone_inputs(b), state=b["state"].to(model.device),
                                          state_mask=b.get("state_mask"), embodiment_id=b["embodiment_id"],
                                          generator=g, num_steps=self.num_steps)
            pred = pred.float().cpu()
            if not bool(torch.isfinite(pred).all()):
                raise FloatingPointError(f"vla_offline: non-finite predicted actions in batch {i}")
            target = b["action"]
            sums["pred"] += float(((pred - target) ** 2)[m].sum())
            sums["mean"] += float((target ** 2)[m].sum())
            n_entries += int(m.sum())
            if "copy_action" in b:
                sums["copy"] += float(((b["copy_action"] - target) ** 2)[m].sum())
                n_copy += int(m.sum())
            raw_pred, raw_gt = norm.denormalize(pred), norm.denormalize(target)
            mm = m[..., :norm.dim]
            masks = norm.split(mm)
            for k, part in norm.split((raw_pred - raw_gt) ** 2).items():
                per_key[k] += float(part[masks[k]].sum())
                per_key_n[k] += int(masks[k].sum())
            if with_bridge and "stage1" in b:
                codes = model.code_targets(b)
                terms = model.model.bridge_ce_predictors(enc["bridge_hidden"], codes)
                hits += float(terms["accuracy"]) * int(terms["count"])
                codes_n += int(terms["count"])
                hist.update(codes)
            if len(shown) < self.figure_samples:
                take = min(self.figure_samples - len(shown), pred.shape[0])
                for s in range(take):
                    shown.append({"pred": raw_pred[s], "gt": raw_gt[s], "mask": mm[s],
                                  "copy": norm.denormalize(b["copy_action"][s]) if "copy_action" in b else None,
                                  "text": b["language"][s]})
        if n_entries == 0:
            raise ValueError(f"vla_offline: the {self.split} split has no valid action entries")
        out = {"denoised_action_mse": sums["pred"] / n_entries, "baseline_mean_action_mse": sums["mean"] / n_entries,
               "action_entries": float(n_entries)}
        if n_copy:
            out["baseline_copy_state_mse"] = sums["copy"] / n_copy
        for k in per_key:
            if per_key_n[k]:
                out[f"action_rmse_rad/{k}"] = math.sqrt(per_key[k] / per_key_n[k])
        if codes_n:
            out["bridge_accuracy"] = hits / codes_n
            out["bridge_majority_accuracy"] = hist.majority_accuracy()
            out["bridge_chance_accuracy"] = hist.chance_accuracy()
        if shown and cfg is not None and cfg.get("paths") is not None:
            path = Path(str(cfg.paths.output_dir)) / "action_chunks.png"
            plot_action_chunks(shown, norm, self.figure_keys, path,
                               title=f"{getattr(source, 'label', 'VLA')}: denoised MSE {out['denoised_action_mse']:.3f}"
                                     f" (mean action {out['baseline_mean_action_mse']:.3f}, copy state "
                                     f"{out.get('baseline_copy_state_mse', float('nan')):.3f})")
            log.info("wrote %s", path)
        return out


def plot_action_chunks(samples: list[Mapping[str, Any]], norm, keys: tuple[str, ...], path: str | Path, *,
                       title: str = "") -> Path:
    """A grid: a row per sample, a column per action key (its joint that moves most across the drawn samples'
    ground truth); ground truth solid, prediction dashed, the copy-the-state baseline dotted, in radians over the
    16-step chunk."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    names = dict(norm.keys)
    keys = tuple(k for k in keys if k in names) or tuple(k for k, _ in norm.keys)[:4]
    joint = {}
    for k in keys:
        gt = torch.stack([norm.split(s["gt"])[k] for s in samples])  # (S, T, d)
        joint[k] = int((gt.amax(1) - gt.amin(1)).mean(0).argmax())
    fig = Figure(figsize=(3.2 * len(keys), 2.3 * len(samples) + 0.6), constrained_layout=True)
    axes = fig.subplots(len(samples), len(keys), squeeze=False)
    for r, s in enumerate(samples):
        for c, k in enumerate(keys):
            ax, j = axes[r][c], joint[k]
            t = range(s["gt"].shape[0])
            ax.plot(t, norm.split(s["gt"])[k][:, j].numpy(), "k-", lw=1.8, label="ground truth")
            ax.plot(t, norm.split(s["pred"])[k][:, j].numpy(), "C3--", lw=1.5, label="VLA (4 Euler steps)")
            if s.get("copy") is not None:
                ax.plot(t, norm.split(s["copy"])[k][:, j].numpy(), "C0:", lw=1.2, label="copy current state")
            if r == 0:
                ax.set_title(f"{k}[{j}] (rad)", fontsize=9)
            if c == 0:
                text = str(s.get("text", ""))
                ax.set_ylabel(f"sample {r}\n{text[:34]}", fontsize=7)
            if r == len(samples) - 1:
                ax.set_xlabel("chunk step")
            ax.tick_params(labelsize=7)
    axes[0][0].legend(fontsize=6, loc="best")
    if title:
        fig.suptitle(title, fontsize=9)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
