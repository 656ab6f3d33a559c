"""The stage-2 VLA (App. E-b, Table VII; docs/design.md §10) as a plain ``nn.Module`` with the released checkpoint's
layout, and its ``save_pretrained`` / ``load_pretrained`` (training lives in :mod:`~.module`).

::

    backbone (Qwen2.5-VL) ── hidden (B, L, D) ─┬─ last N positions ── bridge_ce_predictors ── code logits
                                               └─ the rest (padding masked) ─┐
    merged image tokens (detached) + image_type_embedding.weight[1] ─────────┴─► context (B, S, D)
    context, state, embodiment ── action_head (flow matching) ── actions (B, 16, 128)

Parameters (released names): ``backbone.eagle_model.{visual,language_model}.*``, ``action_head.*``,
``image_type_embedding.weight`` (Embedding(3, D)) and ``bridge_ce_predictors.*`` (not in the released files).
At the paper's sizes: 3,754,622,976 + 1,078,721,536 + 6,144 = 4,833,350,656 parameters without the bridge heads.

Checkpoint directory (the released layout)::

    config.json                         model_type "gala", format_version, backbone_cfg, action_head_cfg, bridge_cfg
    model-0000k-of-0000n.safetensors    the state dict in shards (bridge heads only with include_bridge_heads)
    model.safetensors.index.json        {"metadata": {"total_size": bytes}, "weight_map": {key: shard}}
    experiment_cfg/metadata.json        normalisation statistics per embodiment (``metadata``)

Loading is strict: only ``bridge_ce_predictors.*`` may be missing or unexpected; any other difference (keys or
shapes) is a :class:`~gala_exp.models.factory.StateDictMismatchError` naming the keys, raised before any tensor
is copied.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from gala_exp.models.factory import StateDictMismatchError
from gala_exp.models.vla.action_head import FlowMatchingActionHead
from gala_exp.models.vla.backbone import QwenVLBackbone, plain
from gala_exp.models.vla.bridge import BridgeHeads, BridgeSpec, zero_frozen_rows_

__all__ = ["BRIDGE_PREFIX", "CHECKPOINT_FORMAT", "MODEL_TYPE", "GalaVLA", "read_state_dir", "write_state_dir"]

MODEL_TYPE = "gala"
CHECKPOINT_FORMAT = 1
BRIDGE_PREFIX = "bridge_ce_predictors."
IMAGE_TYPE = 1  # the row of image_type_embedding added to the image tokens of the context
_LIST = 12


def _names(keys: list[str]) -> str:
    return "[" + ", ".join(keys[:_LIST]) + (f", ... and {len(keys) - _LIST} more" if len(keys) > _LIST else "") + "]"


class GalaVLA(nn.Module):
    """Backbone + action head + image-type embedding + bridge heads (module docstring).

    Args:
        backbone: :class:`~.backbone.QwenVLBackbone` (hidden size D).
        action_head: :class:`~.action_head.FlowMatchingActionHead` with ``backbone_embedding_dim`` = D.
        bridge: the :class:`~.bridge.BridgeSpec` (N tokens, their streams).
        bridge_rows: ids [start, end) of the bridge tokens (end - start = N), or None (no gradient mask: a layout
            built without a tokenizer, e.g. on the meta device). The mask is :meth:`mask_frozen_embedding_grad`,
            applied to the gradient before each optimiser step (not a hook on the parameter, which FSDP's
            flattened parameters may bypass).
        bridge_head: ``per_codebook`` | ``single`` (:class:`~.bridge.BridgeHeads`); single_codebook_size: its K.
        tune_all_llm_embedding: train every embedding row, not only the bridge rows.
        tune_action_head: the action model trains (Table VII: yes).
        metadata: JSON-able normalisation statistics per embodiment (written to experiment_cfg/metadata.json).
    """

    def __init__(self, backbone: QwenVLBackbone, action_head: FlowMatchingActionHead, bridge: BridgeSpec, *,
                 bridge_rows: tuple[int, int] | None = None, bridge_head: str = "per_codebook",
                 single_codebook_size: int = 128, tune_all_llm_embedding: bool = False,
                 tune_action_head: bool = True, metadata: Mapping[str, Any] | None = None) -> None:
        super().__init__()
        D = backbone.hidden_size
        if action_head.vlln.normalized_shape[0] != D:
            raise ValueError(f"the action head reads a {action_head.vlln.normalized_shape[0]}-d context but the "
                             f"backbone's hidden size is {D}")
        self.backbone = backbone
        self.action_head = action_head.requires_grad_(tune_action_head)
        self.image_type_embedding = nn.Embedding(3, D)
        self.bridge_ce_predictors = BridgeHeads(bridge, D, mode=bridge_head, single_codebook_size=single_codebook_size)
        self.bridge = bridge
        self.bridge_head, self.single_codebook_size = bridge_head, single_codebook_size
        self.tune_all_llm_embedding = tune_all_llm_embedding
        self.metadata = plain(dict(metadata or {}))
        self.bridge_rows = None
        if bridge.num_tokens == 0:  # no latent actions: no bridge tokens, so no embedding row trains either
            if bridge_rows is not None and int(bridge_rows[1]) != int(bridge_rows[0]):
                raise ValueError(f"a bridge without tokens cannot have bridge_rows {tuple(bridge_rows)}")
            if not tune_all_llm_embedding:
                self.embedding_weight.requires_grad_(False)
        elif bridge_rows is not None:
            start, end = (int(x) for x in bridge_rows)
            if end - start != bridge.num_tokens:
                raise ValueError(f"bridge_rows [{start}, {end}) hold {end - start} ids but the bridge has "
                                 f"{bridge.num_tokens} tokens")
            if end > backbone.vocab_rows:
                raise ValueError(f"the tokenizer with its bridge tokens has {end} ids but the embedding only "
                                 f"{backbone.vocab_rows} rows (the embedding is never resized)")
            self.bridge_rows = (start, end)
            emb = self.embedding_weight
            emb.requires_grad_(True)  # Table VII: the bridge embedding trains, even with a frozen LLM

    @property
    def embedding_weight(self) -> nn.Parameter:
        return self.backbone.eagle_model.get_input_embeddings().weight

    def mask_frozen_embedding_grad(self, flat_offset: int = 0) -> None:
        """Zero the embedding gradient outside the bridge rows (:func:`~.bridge.zero_frozen_rows_`) unless every
        row trains; call it between backward and the optimiser step (``VLAModule.on_before_optimizer_step``).
        ``flat_offset``: where a sharded 1-D view of the gradient starts in the flattened matrix (FSDP)."""
        emb = self.embedding_weight
        if self.bridge_rows is None or self.tune_all_llm_embedding or emb.grad is None:
            return
        zero_frozen_rows_(emb.grad, *self.bridge_rows, (self.backbone.vocab_rows, self.backbone.hidden_size),
                          flat_offset)

    @property
    def num_bridge_tokens(self) -> int:
        return self.bridge.num_tokens

    # ------------------------------------------------------------------ forward pieces
    def encode(self, inputs: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """Backbone inputs (``input_ids``, ``attention_mask`` left-padded and ending in the bridge tokens,
        ``pixel_values``, ``image_grid_thw``) -> ``context`` (B, S, D), ``context_mask`` (B, S) bool,
        ``bridge_hidden`` (B, N, D)."""
        ids, N = inputs["input_ids"], self.num_bridge_tokens
        if ids.ndim != 2 or ids.shape[1] <= N:
            raise ValueError(f"input_ids must be (B, L) with L > {N} bridge tokens, got {tuple(ids.shape)}")
        cut = ids.shape[1] - N  # the bridge positions are [cut, L); none without latent actions (x[:, -0:] is all)
        if self.bridge_rows is not None:
            want = torch.arange(*self.bridge_rows, device=ids.device)
            if not bool((ids[:, cut:] == want).all()):
                raise ValueError(f"every row must end in the {N} bridge tokens (ids {list(range(*self.bridge_rows))})"
                                 " after left padding")
        out = self.backbone(ids, inputs["attention_mask"], inputs["pixel_values"], inputs["image_grid_thw"])
        if not bool(out.attention_mask[:, cut:].all()):
            raise ValueError("the bridge positions must be real tokens (attention_mask 1): pad on the left")
        image = out.image_embeds + self.image_type_embedding.weight[IMAGE_TYPE].to(out.image_embeds.dtype)
        context = torch.cat([out.hidden[:, :cut], image.to(out.hidden.dtype)], dim=1)
        context_mask = torch.cat([out.attention_mask[:, :cut], out.image_mask], dim=1)
        return {"context": context, "context_mask": context_mask, "bridge_hidden": out.hidden[:, cut:]}

    @staticmethod
    def _state(state: Tensor, state_mask: Tensor | None) -> Tensor:
        if state_mask is None:
            return state
        if state_mask.shape != state.shape or state_mask.dtype != torch.bool:
            raise ValueError(f"state_mask must be {tuple(state.shape)} bool, got {state_mask.dtype} "
                             f"{tuple(state_mask.shape)}")
        return torch.where(state_mask, state, torch.zeros_like(state))

    def losses(self, inputs: Mapping[str, Tensor], *, state: Tensor, action: Tensor, action_mask: Tensor,
               embodiment_id: Tensor, code_targets: Tensor, has_action: Tensor | None = None,
               state_mask: Tensor | None = None, noise: Tensor | None = None,
               t: Tensor | None = None) -> dict[str, Tensor]:
        """-> ``action`` (masked flow-matching MSE; samples with ``has_action`` False add nothing), ``bridge``
        (masked cross-entropy), ``bridge_accuracy``, per-stream ``bridge_accuracy/<stream>``, ``action_entries``,
        ``bridge_codes``. The action loss flows into the backbone (Table VII: not detached)."""
        enc = self.encode(inputs)
        B = enc["context"].shape[0]
        mask = action_mask
        if has_action is not None:
            if has_action.shape != (B,) or has_action.dtype != torch.bool:
                raise ValueError(f"has_action must be ({B},) bool, got {has_action.dtype} {tuple(has_action.shape)}")
            mask = action_mask & has_action[:, None, None]
        head = self.action_head(enc["context"], self._state(state, state_mask), action, mask, embodiment_id,
                                context_mask=enc["context_mask"], noise=noise, t=t)
        bridge = self.bridge_ce_predictors(enc["bridge_hidden"], code_targets)
        out = {"action": head["loss"], "bridge": bridge["loss"], "action_entries": mask.sum()}
        if self.num_bridge_tokens == 0:  # no latent actions: no bridge accuracy to report (not a 0)
            return out
        out.update({"bridge_accuracy": bridge["accuracy"], "bridge_codes": bridge["count"]})
        out.update({f"bridge_{k}": v for k, v in bridge.items() if k.startswith("accuracy/")})
        return out

    @torch.no_grad()
    def get_action(self, inputs: Mapping[str, Tensor], *, state: Tensor, embodiment_id: Tensor,
                   state_mask: Tensor | None = None, noise: Tensor | None = None,
                   generator: torch.Generator | None = None, num_steps: int | None = None) -> Tensor:
        """Actions (B, 16, 128) (normalised, padded), by Euler integration from ``noise`` / ``generator``."""
        return self.infer(inputs, state=state, embodiment_id=embodiment_id, state_mask=state_mask, noise=noise,
                          generator=generator, num_steps=num_steps)[0]

    @torch.no_grad()
    def infer(self, inputs: Mapping[str, Tensor], *, state: Tensor, embodiment_id: Tensor,
              state_mask: Tensor | None = None, noise: Tensor | None = None, generator: torch.Generator | None = None,
              num_steps: int | None = None) -> tuple[Tensor, dict[str, Tensor]]:
        """(:meth:`get_action`'s actions, :meth:`encode`'s output): one backbone pass for the actions and whatever
        else reads the encoding (the bridge's hidden states, an offline evaluation, a fingerprint)."""
        enc = self.encode(inputs)
        actions = self.action_head.get_action(enc["context"], self._state(state, state_mask), embodiment_id,
                                              enc["context_mask"], noise=noise, generator=generator,
                                              num_steps=num_steps)
        return actions, enc

    # ------------------------------------------------------------------ checkpoints
    def config_dict(self) -> dict[str, Any]:
        return {
            "model_type": MODEL_TYPE, "format_version": CHECKPOINT_FORMAT,
            "backbone_cfg": self.backbone.backbone_config(),
            "action_head_cfg": dict(self.action_head.config),
            "bridge_cfg": {"streams": self.bridge.to_list(), "num_tokens": self.bridge.num_tokens,
                           "head": self.bridge_head, "single_codebook_size": self.single_codebook_size,
                           "token_rows": list(self.bridge_rows) if self.bridge_rows else None,
                           "tune_all_llm_embedding": self.tune_all_llm_embedding},
        }

    def save_pretrained(self, directory: str | os.PathLike, *, max_shard_size: int = 5 * 1024 ** 3,
                        include_bridge_heads: bool = False) -> Path:
        """Write the checkpoint directory (module docstring); -> its path. The bridge heads are left out unless
        ``include_bridge_heads`` (the released files have none)."""
        root = Path(directory)
        root.mkdir(parents=True, exist_ok=True)
        (root / "config.json").write_text(json.dumps(self.config_dict(), indent=2, sort_keys=True) + "\n")
        (root / "experiment_cfg").mkdir(exist_ok=True)
        (root / "experiment_cfg" / "metadata.json").write_text(json.dumps(self.metadata, indent=2, sort_keys=True)
                                                               + "\n")
        state = {k: v for k, v in self.state_dict().items() if include_bridge_heads or not k.startswith(BRIDGE_PREFIX)}
        write_state_dir(root, state, max_shard_size=max_shard_size)
        return root

    @classmethod
    def from_config(cls, config: Mapping[str, Any]) -> GalaVLA:
        """A freshly initialised model from a checkpoint's config.json."""
        if config.get("model_type") != MODEL_TYPE:
            raise ValueError(f"config.json has model_type {config.get('model_type')!r}, expected {MODEL_TYPE!r}")
        if config.get("format_version", CHECKPOINT_FORMAT) != CHECKPOINT_FORMAT:
            raise ValueError(f"checkpoint format {config.get('format_version')} is not {CHECKPOINT_FORMAT}")
        b = dict(config["backbone_cfg"])
        backbone = QwenVLBackbone(b.pop("text"), b.pop("vision"), token_ids=b.pop("token_ids"), **b)
        head = FlowMatchingActionHead(**config["action_head_cfg"])
        bc = config["bridge_cfg"]
        rows = tuple(bc["token_rows"]) if bc.get("token_rows") else None
        return cls(backbone, head, BridgeSpec.from_list(bc["streams"]), bridge_rows=rows, bridge_head=bc["head"],
                   single_codebook_size=bc["single_codebook_size"],
                   tune_all_llm_embedding=bc.get("tune_all_llm_embedding", False))

    def load_state_strict(self, state: Mapping[str, Tensor], *, source: str) -> None:
        """Load ``state``; only ``bridge_ce_predictors.*`` may be missing or unexpected (module docstring)."""
        expected = self.state_dict()
        missing = sorted(k for k in expected if k not in state and not k.startswith(BRIDGE_PREFIX))
        unexpected = sorted(k for k in state if k not in expected and not k.startswith(BRIDGE_PREFIX))
        shapes = sorted(f"{k}: weights {tuple(state[k].shape)} vs model {tuple(expected[k].shape)}"
                        for k in expected if k in state and tuple(state[k].shape) != tuple(expected[k].shape))
        if missing or unexpected or shapes:
            parts = ([f"{len(missing)} missing key(s) {_names(missing)}"] if missing else []) + \
                    ([f"{len(unexpected)} unexpected key(s) {_names(unexpected)}"] if unexpected else []) + \
                    ([f"{len(shapes)} shape mismatch(es) {_names(shapes)}"] if shapes else [])
            raise StateDictMismatchError(f"{source} does not fit the model of its config.json: " + "; ".join(parts)
                                         + f". Only {BRIDGE_PREFIX}* may differ. Nothing was loaded.")
        self.load_state_dict({k: v for k, v in state.items() if k in expected}, strict=False)

    @classmethod
    def load_pretrained(cls, directory: str | os.PathLike, *, device: str | torch.device = "cpu") -> GalaVLA:
        """The model of a checkpoint directory, weights loaded strictly, in eval mode."""
        root = Path(directory)
        cfg_path = root / "config.json"
        if not cfg_path.is_file():
            raise FileNotFoundError(f"{root} is not a GALA checkpoint directory (no config.json)")
        model = cls.from_config(json.loads(cfg_path.read_text()))
        model.load_state_strict(read_state_dir(root), source=f"checkpoint {root}")
        meta = root / "experiment_cfg" / "metadata.json"
        model.metadata = json.loads(meta.read_text()) if meta.is_file() else {}
        return model.to(device).eval()


def write_state_dir(root: Path, state: Mapping[str, Tensor], *, max_shard_size: int) -> list[str]:
    """Shard ``state`` in key order into ``model-0000k-of-0000n.safetensors`` of at most ``max_shard_size`` bytes
    (a larger tensor gets a shard of its own) and write ``model.safetensors.index.json``; -> the shard names."""
    from safetensors.torch import save_file

    shards: list[dict[str, Tensor]] = [{}]
    size, total = 0, 0
    for k, v in state.items():
        t = v.detach().cpu().contiguous().clone()
        n = t.numel() * t.element_size()
        if shards[-1] and size + n > max_shard_size:
            shards.append({})
            size = 0
        shards[-1][k] = t
        size += n
        total += n
    names = [f"model-{i + 1:05d}-of-{len(shards):05d}.safetensors" for i in range(len(shards))]
    for old in root.glob("model-*-of-*.safetensors"):
        old.unlink()
    weight_map = {}
    for name, shard in zip(names, shards):
        save_file(shard, str(root / name), metadata={"format": "pt"})
        weight_map.update(dict.fromkeys(shard, name))
    (root / "model.safetensors.index.json").write_text(
        json.dumps({"metadata": {"total_size": total}, "weight_map": weight_map}, indent=2) + "\n")
    return names


def read_state_dir(root: Path) -> dict[str, Tensor]:
    """The state dict of a sharded checkpoint directory (its index and every shard it names must be present)."""
    from safetensors.torch import load_file

    index = root / "model.safetensors.index.json"
    if not index.is_file():
        if (root / "model.safetensors").is_file():
            return load_file(str(root / "model.safetensors"))
        raise FileNotFoundError(f"{root} has no model.safetensors.index.json (nor model.safetensors)")
    weight_map = json.loads(index.read_text())["weight_map"]
    missing = sorted({s for s in weight_map.values() if not (root / s).is_file()})
    if missing:
        raise FileNotFoundError(f"{root}: shards named by the index are missing: {missing}")
    state: dict[str, Tensor] = {}
    for shard in sorted(set(weight_map.values())):
        part = load_file(str(root / shard))
        wrong = sorted(k for k in part if weight_map.get(k) != shard)
        if wrong:
            raise StateDictMismatchError(f"{root / shard} holds keys its index does not place there: {_names(wrong)}")
        state.update(part)
    absent = sorted(k for k in weight_map if k not in state)
    if absent:
        raise StateDictMismatchError(f"{root}: keys in the index but in no shard: {_names(absent)}")
    return state
