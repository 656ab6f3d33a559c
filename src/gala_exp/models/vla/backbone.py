"""The stage-2 vision-language backbone (docs/design.md §10): transformers' ``Qwen2_5_VLModel`` as ``eagle_model``, so
its parameters carry the released names ``backbone.eagle_model.{visual,language_model}.*``.

::

    image uint8 (B, H, W, 3) ── Qwen2-VL image processor (PIL; no torchvision) ──► pixel_values (ΣP, 3·2·14·14),
                                                                                     image_grid_thw (B, 3)
    pixel_values ── visual: patch embed + 32 blocks (frozen) ── merger (2x2 -> LM width; the "projector") ──► merged
    prompt ids with <|image_pad|> x n_i ── language_model (all layers; the merged tokens scattered into the
      <|image_pad|> positions; M-RoPE positions from the grid) ── last hidden state (= final norm) ──► (B, L, D)

Features are the last hidden state; padded positions are zeros. The merged image embeddings are returned a second
time, detached (the same values as re-running the frozen tower under ``no_grad``, for half the cost), for the
action context. A 224 x 224 image is a [1, 16, 16] patch grid -> 256 patches -> 64 merged tokens.

Weights: ``pretrained`` reads a local model directory (``path``, else the ``GALA_BACKBONE_PATH`` environment
variable); a missing or incomplete directory is one error naming what is missing. Nothing is downloaded.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

log = logging.getLogger(__name__)

__all__ = ["BACKBONE_PATH_ENV", "QWEN2_5_VL_3B_TEXT", "QWEN2_5_VL_3B_VISION", "BackboneOutput", "QwenVLBackbone",
           "check_model_dir", "qwen_vl_config", "resolve_model_dir"]

BACKBONE_PATH_ENV = "GALA_BACKBONE_PATH"

#: Qwen2.5-VL-3B's language model (docs/design.md §10): 3,085,938,688 parameters.
QWEN2_5_VL_3B_TEXT: dict[str, Any] = {
    "vocab_size": 151936, "hidden_size": 2048, "intermediate_size": 11008, "num_hidden_layers": 36,
    "num_attention_heads": 16, "num_key_value_heads": 2, "max_position_embeddings": 128000, "rms_norm_eps": 1e-6,
    "rope_parameters": {"rope_type": "default", "rope_theta": 1000000.0, "mrope_section": [16, 24, 24]},
}
#: Qwen2.5-VL-3B's vision tower (docs/design.md §10): 668,684,288 parameters.
QWEN2_5_VL_3B_VISION: dict[str, Any] = {
    "depth": 32, "hidden_size": 1280, "intermediate_size": 3420, "num_heads": 16, "patch_size": 14,
    "temporal_patch_size": 2, "spatial_merge_size": 2, "out_hidden_size": 2048,
    "fullatt_block_indexes": [7, 15, 23, 31], "window_size": 112, "tokens_per_second": 2, "in_channels": 3,
    "hidden_act": "silu",
}
_QWEN_TOKEN_IDS = {"image_token_id": 151655, "video_token_id": 151656, "vision_start_token_id": 151652,
                   "vision_end_token_id": 151653}


def plain(value: Any) -> Any:
    """Config containers (OmegaConf's included) -> plain dicts and lists, recursively (transformers' configs
    type-check their fields)."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return [plain(v) for v in value]
    return value


def resolve_model_dir(path: str | os.PathLike | None) -> Path | None:
    """``path``, else ``$GALA_BACKBONE_PATH``, else None."""
    path = path or os.environ.get(BACKBONE_PATH_ENV) or None
    return None if path is None else Path(path).expanduser()


def check_model_dir(path: str | os.PathLike | None) -> Path:
    """The local model directory, checked: ``config.json``, the weights (``model.safetensors``, or the index and
    every shard it names), the tokenizer. Raises one FileNotFoundError naming everything missing."""
    root = resolve_model_dir(path)
    if root is None:
        raise FileNotFoundError(
            f"no backbone weights: set model.backbone.path or ${BACKBONE_PATH_ENV} to a local Qwen2.5-VL directory "
            "(config.json, *.safetensors, tokenizer.json). Nothing is downloaded.")
    if not root.is_dir():
        raise FileNotFoundError(f"backbone directory {root} does not exist (model.backbone.path / "
                                f"${BACKBONE_PATH_ENV}). Nothing is downloaded.")
    missing = []
    if not (root / "config.json").is_file():
        missing.append("config.json")
    index = root / "model.safetensors.index.json"
    if index.is_file():
        shards = sorted(set(json.loads(index.read_text()).get("weight_map", {}).values()))
        missing += [s for s in shards if not (root / s).is_file()]
        if not shards:
            missing.append("weights named by model.safetensors.index.json (its weight_map is empty)")
    elif not (root / "model.safetensors").is_file():
        missing.append("model.safetensors or model.safetensors.index.json")
    if not (root / "tokenizer.json").is_file() and not (root / "vocab.json").is_file():
        missing.append("tokenizer.json (or vocab.json + merges.txt)")
    if missing:
        raise FileNotFoundError(f"backbone directory {root} is incomplete; missing: {', '.join(missing)}. "
                                "Nothing is downloaded.")
    return root


def resolve_attn_implementation(name: str) -> str:
    """``flash_attention_2`` (Table VII) where the ``flash_attn`` package and a CUDA device are there, else ``sdpa``
    with a log line saying so; any other name passes unchanged."""
    if name != "flash_attention_2":
        return name
    import importlib.util

    if importlib.util.find_spec("flash_attn") is not None and torch.cuda.is_available():
        return name
    why = "no CUDA device" if importlib.util.find_spec("flash_attn") is not None else "flash_attn is not installed"
    log.info("attention: FlashAttention-2 asked for (Table VII) but %s: using PyTorch SDPA", why)
    return "sdpa"


def qwen_vl_config(text: Mapping[str, Any], vision: Mapping[str, Any], token_ids: Mapping[str, int] | None = None,
                   attn_implementation: str = "sdpa"):
    """A ``Qwen2_5_VLConfig`` from the language-model and vision-tower sizes; ``token_ids`` (image / video pad,
    vision start / end, pad) default to Qwen's own ids. Embeddings are tied, as in Qwen2.5-VL-3B."""
    from transformers import Qwen2_5_VLConfig

    ids = {**_QWEN_TOKEN_IDS, **{k: v for k, v in (token_ids or {}).items() if k in _QWEN_TOKEN_IDS}}
    text = dict(text)
    text.setdefault("use_sliding_window", False)
    if token_ids:  # the tokenizer's own ids (a tiny vocabulary has no Qwen bos / eos rows)
        text["pad_token_id"] = token_ids.get("pad_token_id")
        text["eos_token_id"] = token_ids.get("eos_token_id")
        text["bos_token_id"] = None
    cfg = Qwen2_5_VLConfig(text_config=text, vision_config=dict(vision), tie_word_embeddings=True, **ids)
    cfg._attn_implementation = attn_implementation
    cfg.text_config._attn_implementation = attn_implementation
    cfg.vision_config._attn_implementation = attn_implementation
    return cfg


class BackboneOutput(dict):
    """``hidden`` (B, L, D) last hidden state (zeros at padding); ``attention_mask`` (B, L) bool; ``image_embeds``
    (B, n, D) detached merged image tokens, zero-padded to the batch's largest image; ``image_mask`` (B, n) bool."""

    def __getattr__(self, key: str) -> Any:
        try:
            return self[key]
        except KeyError as exc:
            raise AttributeError(key) from exc


class QwenVLBackbone(nn.Module):
    """Qwen2.5-VL as the VLA backbone (module docstring).

    Args:
        text, vision: sizes of the language model and vision tower (``Qwen2_5_VLTextConfig`` /
            ``Qwen2_5_VLVisionConfig`` keys), for a randomly initialised model; with ``pretrained`` they are
            checked against the directory's config.
        token_ids: ``image_token_id``, ``video_token_id``, ``vision_start_token_id``, ``vision_end_token_id``,
            ``pad_token_id``, ``eos_token_id`` of the tokenizer (:func:`~.tokenizer.special_token_ids`); with
            ``pretrained`` they must match the directory's config.
        pretrained: read the weights of the local directory ``path`` (or ``$GALA_BACKBONE_PATH``).
        path: the local model directory.
        attn_implementation: ``sdpa`` (CPU and GPU), ``eager``, or ``flash_attention_2`` (Table VII, GPUs).
        tune_llm, tune_projector, tune_visual: which parts train (Table VII: LLM yes, projector yes, visual no).
        min_pixels, max_pixels: the image processor's resize bounds (224 x 224 stays 224 x 224 by default).
        dtype: parameter dtype of a pretrained model (``float32`` / ``bfloat16``).
    """

    def __init__(self, text: Mapping[str, Any] | None = None, vision: Mapping[str, Any] | None = None, *,
                 token_ids: Mapping[str, int] | None = None, pretrained: bool = False,
                 path: str | os.PathLike | None = None, attn_implementation: str = "sdpa", tune_llm: bool = True,
                 tune_projector: bool = True, tune_visual: bool = False, min_pixels: int = 56 * 56,
                 max_pixels: int = 28 * 28 * 1280, dtype: str = "float32") -> None:
        super().__init__()
        from transformers import Qwen2_5_VLModel

        text, vision, token_ids = plain(text), plain(vision), plain(token_ids)
        attn_implementation = resolve_attn_implementation(attn_implementation)
        if pretrained:
            root = check_model_dir(path)
            self.eagle_model = self._load(root, text, vision, token_ids, attn_implementation, dtype)
        else:
            if text is None or vision is None:
                raise ValueError("a randomly initialised backbone needs its text and vision sizes")
            self.eagle_model = Qwen2_5_VLModel(qwen_vl_config(text, vision, token_ids, attn_implementation))
        cfg = self.eagle_model.config
        self.image_token_id = int(cfg.image_token_id)
        self.hidden_size = int(cfg.text_config.hidden_size)
        self.vocab_rows = int(self.eagle_model.get_input_embeddings().weight.shape[0])
        self.merge_size = int(cfg.vision_config.spatial_merge_size)
        self.min_pixels, self.max_pixels = int(min_pixels), int(max_pixels)
        self._processor = None
        self.set_trainable(tune_llm=tune_llm, tune_projector=tune_projector, tune_visual=tune_visual)

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _load(root: Path, text, vision, token_ids, attn_implementation: str, dtype: str):
        from transformers import Qwen2_5_VLModel

        model, info = Qwen2_5_VLModel.from_pretrained(
            str(root), local_files_only=True, dtype=getattr(torch, dtype), attn_implementation=attn_implementation,
            output_loading_info=True)
        if info.get("missing_keys"):
            keys = sorted(info["missing_keys"])
            raise ValueError(f"backbone weights in {root} lack {len(keys)} parameter(s) of Qwen2_5_VLModel, e.g. "
                             f"{keys[:8]}; refusing a partly random backbone")
        if info.get("mismatched_keys"):
            raise ValueError(f"backbone weights in {root} have shape mismatches: {info['mismatched_keys'][:8]}")
        cfg = model.config
        bad = []
        for name, sizes, sub in (("text", text, cfg.text_config), ("vision", vision, cfg.vision_config)):
            for k, v in (sizes or {}).items():
                have = getattr(sub, k, None)
                if k != "rope_parameters" and have is not None and have != v and list(np.atleast_1d(have)) != v:
                    bad.append(f"{name}.{k}: config {v!r} vs directory {have!r}")
        for k, v in (token_ids or {}).items():
            have = getattr(cfg, k, None) if k in _QWEN_TOKEN_IDS else None
            if have is not None and have != v:
                bad.append(f"{k}: tokenizer {v} vs directory config {have}")
        if bad:
            raise ValueError(f"backbone directory {root} does not match the configured backbone: " + "; ".join(bad))
        return model

    def set_trainable(self, *, tune_llm: bool, tune_projector: bool, tune_visual: bool) -> None:
        """requires_grad of the LM, the merger (projector) and the rest of the vision tower."""
        self.tune_llm, self.tune_projector, self.tune_visual = tune_llm, tune_projector, tune_visual
        self.eagle_model.language_model.requires_grad_(tune_llm)
        self.eagle_model.visual.requires_grad_(tune_visual)
        self.eagle_model.visual.merger.requires_grad_(tune_projector or tune_visual)

    def backbone_config(self) -> dict[str, Any]:
        """The sizes that rebuild this backbone (config.json's ``backbone_cfg``)."""
        cfg = self.eagle_model.config
        text, vision = cfg.text_config.to_dict(), cfg.vision_config.to_dict()
        drop = {"architectures", "dtype", "torch_dtype", "transformers_version", "model_type", "_name_or_path",
                "output_attentions", "output_hidden_states", "return_dict", "chunk_size_feed_forward",
                "id2label", "label2id", "problem_type", "tie_word_embeddings", "layer_types", "base_config_key"}
        return {
            "text": {k: v for k, v in text.items() if k not in drop},
            "vision": {k: v for k, v in vision.items() if k not in drop},
            "token_ids": {k: int(getattr(cfg, k)) for k in _QWEN_TOKEN_IDS}
            | {k: getattr(cfg.text_config, k) for k in ("pad_token_id", "eos_token_id")},
            "attn_implementation": cfg._attn_implementation, "tune_llm": self.tune_llm,
            "tune_projector": self.tune_projector, "tune_visual": self.tune_visual,
            "min_pixels": self.min_pixels, "max_pixels": self.max_pixels,
        }

    # ------------------------------------------------------------------ inputs
    @property
    def image_processor(self):
        """transformers' PIL-based Qwen2-VL image processor with this tower's patch, temporal and merge sizes."""
        if self._processor is None:
            from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import Qwen2VLImageProcessorPil

            v = self.eagle_model.config.vision_config
            self._processor = Qwen2VLImageProcessorPil(
                patch_size=v.patch_size, temporal_patch_size=v.temporal_patch_size, merge_size=v.spatial_merge_size,
                size={"shortest_edge": self.min_pixels, "longest_edge": self.max_pixels})
        return self._processor

    def process_images(self, images: Tensor | Sequence[np.ndarray]) -> tuple[Tensor, Tensor]:
        """uint8 images (B, H, W, 3) -> pixel_values (ΣP, 3 · T · p · p) float32, image_grid_thw (B, 3) int64."""
        if isinstance(images, Tensor):
            if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != torch.uint8:
                raise ValueError(f"image must be uint8 (B, H, W, 3), got {images.dtype} {tuple(images.shape)}")
            arrays = list(images.cpu().numpy())
        else:
            arrays = [np.asarray(a) for a in images]
            if any(a.ndim != 3 or a.shape[-1] != 3 or a.dtype != np.uint8 for a in arrays):
                raise ValueError("images must be uint8 (H, W, 3) arrays")
        if not arrays:
            raise ValueError("no images")
        out = self.image_processor(images=arrays, return_tensors="pt")
        return out["pixel_values"].float(), out["image_grid_thw"].long()

    def num_image_tokens(self, image_grid_thw: Tensor) -> list[int]:
        """Merged tokens per image: t · h · w / merge² (64 for a 224 x 224 image)."""
        return (image_grid_thw.prod(-1) // self.merge_size ** 2).tolist()

    # ------------------------------------------------------------------ forward
    def image_embeddings(self, pixel_values: Tensor, image_grid_thw: Tensor) -> Tensor:
        """(Σn, D) merged image tokens; the graph starts where parameters train (the merger, unless the tower does)."""
        visual = self.eagle_model.visual
        grad = torch.is_grad_enabled() and any(p.requires_grad for p in visual.parameters())
        with torch.set_grad_enabled(grad):
            return visual(pixel_values.to(visual.dtype), grid_thw=image_grid_thw).pooler_output

    def forward(self, input_ids: Tensor, attention_mask: Tensor, pixel_values: Tensor,
                image_grid_thw: Tensor) -> BackboneOutput:
        """input_ids, attention_mask (B, L) left-padded, one image per row (its ``<|image_pad|>`` run);
        pixel_values (ΣP, ·), image_grid_thw (B, 3) -> :class:`BackboneOutput`."""
        from transformers.modeling_outputs import BaseModelOutputWithPooling

        B = input_ids.shape[0]
        if image_grid_thw.shape != (B, 3):
            raise ValueError(f"image_grid_thw must be ({B}, 3): one image per sample, got "
                             f"{tuple(image_grid_thw.shape)}")
        if attention_mask.shape != input_ids.shape:
            raise ValueError(f"attention_mask {tuple(attention_mask.shape)} must match input_ids "
                             f"{tuple(input_ids.shape)}")
        if int(input_ids.max()) >= self.vocab_rows:
            raise ValueError(f"token id {int(input_ids.max())} exceeds the embedding's {self.vocab_rows} rows")
        sizes = self.num_image_tokens(image_grid_thw)
        image_pos = input_ids == self.image_token_id
        per_row = image_pos.sum(1).tolist()
        if per_row != sizes:
            raise ValueError(f"each row needs as many {self.image_token_id} (<|image_pad|>) tokens as its image has "
                             f"merged tokens: rows have {per_row}, images {sizes}")
        merged = self.image_embeddings(pixel_values, image_grid_thw)
        splits = torch.split(merged, sizes)
        out = self.eagle_model(
            input_ids=input_ids, attention_mask=attention_mask, image_grid_thw=image_grid_thw,
            mm_token_type_ids=image_pos.int(), use_cache=False,
            mm_encoder_outputs={"image": BaseModelOutputWithPooling(pooler_output=splits)})
        mask = attention_mask.bool()
        hidden = torch.where(mask[..., None], out.last_hidden_state, torch.zeros_like(out.last_hidden_state))
        n = max(sizes)
        image_embeds = merged.new_zeros(B, n, merged.shape[-1])
        image_mask = torch.zeros(B, n, dtype=torch.bool, device=merged.device)
        for i, s in enumerate(splits):
            image_embeds[i, : s.shape[0]] = s.detach()
            image_mask[i, : s.shape[0]] = True
        return BackboneOutput(hidden=hidden, attention_mask=mask, image_embeds=image_embeds, image_mask=image_mask)
