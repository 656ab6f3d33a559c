"""Stage 2's view of a batch (App. E-b; docs/design.md §10, the authors' released GR-1 pipeline): the ego-view
transform, the sin/cos state encoding, per-key action normalisation in the released key order, and the instruction text.

::

    SampleBatch (datamodule, stage="stage2")            VLA batch (models/vla)
      image   (B, 2, V, 3, H, W) uint8  ── [:, 0, 0] ──► GR1VideoTransform ──► image (B, 224, 224, 3) uint8
      state   (B, S) in state_keys order ─────────────► encode_state ──► state (B, 128): per key [sin v, cos v]
      action  (B, 16, A) in action_keys order ────────► ActionNormalizer ──► action (B, 16, 128), mean-std per key
      language (instruction)  ────────────────────────► instruction_text (the text after "prefix:")

Facts from the released code (docs/design.md §10): GR-1 is embodiment id 24; state keys each as [sin(values),
cos(values)], not normalised, 58-d padded to 128; actions mean-std normalised per key, 29-d in the order right_arm,
right_hand, left_arm, left_hand, waist, padded to 128; the ego view is RoboCasa's letterboxed 256x256 frame whose
content is rows 43..210 (168 x 256), cropped to it, then a 0.95 crop (random in training, centred in evaluation),
resized to 224, colour jitter in training only. The crop is written as fractions of the frame, so the embedded suite's
128x128 renders (letterboxed the same way) crop alike. *Readings*: the jitter's strengths (brightness 0.3, contrast 0.4,
saturation 0.5, hue 0.08: GR00T's GR-1 transform values as we read them) and its hue rotation in YIQ space (no
torchvision here); a dimension whose std is below ``min_std`` is only centred.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields

import numpy as np
import torch
from torch import Tensor

from gala_exp.contracts.gr1 import RELEASED_ORDER

__all__ = ["GR1_EMBODIMENT_ID", "PAD_DIM", "RELEASED_ACTION_KEYS", "ActionNormalizer", "GR1VideoTransform",
           "Stage2Batcher", "actions_follow_state", "embodiment_slots", "encode_state", "instruction_text"]

GR1_EMBODIMENT_ID = 24  # the released checkpoint's GR-1 slot of its 32 per-embodiment MLPs
PAD_DIM = 128  # state and action vectors are padded to this width
RELEASED_ACTION_KEYS = RELEASED_ORDER  # the released key order of the state and action vectors
#: RoboCasa's letterbox: content rows 43..210 of a 256-row frame (168 rows), every column.
CONTENT_TOP, CONTENT_HEIGHT = 43 / 256, 168 / 256


def instruction_text(text: str) -> str:
    """GR00T's coarse-action strings carry a "prefix: instruction" form (``unlocked_waist: pick the ...``): the
    text after the first ':' (stripped), or the whole text when it has none."""
    head, sep, tail = str(text).partition(":")
    out = tail.strip() if sep else head.strip()
    if not out:
        raise ValueError(f"empty instruction in {text!r}")
    return out


def _check_keys(keys: Sequence[tuple[str, int]], what: str) -> list[tuple[str, int]]:
    keys = [(str(k), int(d)) for k, d in keys]
    if not keys or len({k for k, _ in keys}) != len(keys) or any(d < 1 for _, d in keys):
        raise ValueError(f"{what}: need distinct (name, dim >= 1) pairs, got {keys}")
    return keys


def encode_state(state: Tensor, mask: Tensor | None, keys: Sequence[tuple[str, int]], pad: int = PAD_DIM
                 ) -> tuple[Tensor, Tensor]:
    """(B, sum dims) state in ``keys`` order -> (B, pad) [sin v_k, cos v_k] per key k, and its (B, pad) mask.

    An entry whose value is invalid (``mask`` false) is 0 in both its sin and cos slots and masked."""
    keys = _check_keys(keys, "encode_state")
    total = sum(d for _, d in keys)
    if state.ndim != 2 or state.shape[1] < total:
        raise ValueError(f"encode_state: state must be (B, >= {total}) for keys {keys}, got {tuple(state.shape)}")
    if 2 * total > pad:
        raise ValueError(f"encode_state: {2 * total} sin/cos values do not fit in {pad}")
    B = state.shape[0]
    m = torch.ones(B, total, dtype=torch.bool, device=state.device) if mask is None else mask[:, :total].bool()
    x = state[:, :total].double()
    if not bool(torch.isfinite(x[m]).all()):
        raise ValueError("encode_state: a valid state entry is not finite")
    out = torch.zeros(B, pad, dtype=torch.float32, device=state.device)
    out_mask = torch.zeros(B, pad, dtype=torch.bool, device=state.device)
    i = o = 0
    for _, d in keys:
        v, mv = x[:, i:i + d], m[:, i:i + d]
        out[:, o:o + d] = torch.where(mv, torch.sin(v), 0.0).float()
        out[:, o + d:o + 2 * d] = torch.where(mv, torch.cos(v), 0.0).float()
        out_mask[:, o:o + d] = mv
        out_mask[:, o + d:o + 2 * d] = mv
        i, o = i + d, o + 2 * d
    return out, out_mask


@dataclass
class ActionNormalizer:
    """Mean-std normalisation per action key (the released code's), padded to ``pad``.

    ``keys``: (name, dim) in the action vector's order; ``mean`` / ``std``: per key, (dim,) each. Build it from
    training actions with :meth:`fit`, keep it with the checkpoint (:meth:`to_dict` / :meth:`from_dict`)."""

    keys: list[tuple[str, int]]
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]
    pad: int = PAD_DIM
    min_std: float = 1e-6
    _vec: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.keys = _check_keys(self.keys, "ActionNormalizer")
        for k, d in self.keys:
            for name, table in (("mean", self.mean), ("std", self.std)):
                v = np.asarray(table.get(k, []), dtype=np.float64).reshape(-1)
                if v.shape != (d,) or not np.all(np.isfinite(v)):
                    raise ValueError(f"ActionNormalizer: {name}[{k!r}] must be {d} finite values, got {v}")
                table[k] = v
            if np.any(self.std[k] < 0):
                raise ValueError(f"ActionNormalizer: std[{k!r}] is negative")
        if self.dim > self.pad:
            raise ValueError(f"ActionNormalizer: {self.dim} action values do not fit in {self.pad}")
        mean = np.concatenate([self.mean[k] for k, _ in self.keys])
        std = np.concatenate([self.std[k] for k, _ in self.keys])
        self._vec = (mean, np.where(std < self.min_std, 1.0, std))

    @property
    def dim(self) -> int:
        return sum(d for _, d in self.keys)

    @classmethod
    def fit(cls, actions: np.ndarray, mask: np.ndarray | None, keys: Sequence[tuple[str, int]],
            pad: int = PAD_DIM, min_std: float = 1e-6) -> ActionNormalizer:
        """Statistics of (N, sum dims) ``actions`` over their valid entries (``mask``), per dimension; a dimension
        whose std is below ``min_std`` is only centred."""
        keys = _check_keys(keys, "ActionNormalizer.fit")
        a = np.asarray(actions, dtype=np.float64).reshape(-1, np.shape(actions)[-1])
        total = sum(d for _, d in keys)
        m = np.ones_like(a, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(a.shape)
        a, m = a[:, :total], m[:, :total]
        n = m.sum(0)
        if np.any(n == 0):
            raise ValueError(f"ActionNormalizer.fit: action dims {np.nonzero(n == 0)[0].tolist()} have no valid "
                             "value to fit")
        mean = np.where(m, a, 0.0).sum(0) / n
        var = np.where(m, (a - mean) ** 2, 0.0).sum(0) / n
        out_mean, out_std, i = {}, {}, 0
        for k, d in keys:
            out_mean[k], out_std[k] = mean[i:i + d], np.sqrt(var[i:i + d])
            i += d
        return cls(keys, out_mean, out_std, pad=pad, min_std=min_std)

    def _tensors(self, like: Tensor) -> tuple[Tensor, Tensor]:
        mean, std = self._vec
        return (torch.as_tensor(mean, dtype=like.dtype, device=like.device),
                torch.as_tensor(std, dtype=like.dtype, device=like.device))

    def normalize(self, action: Tensor, mask: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """(..., >= dim) raw actions in ``keys`` order -> (..., pad) normalised (zero where invalid or padding) and
        the (..., pad) mask."""
        d = self.dim
        if action.shape[-1] < d:
            raise ValueError(f"normalize: actions have {action.shape[-1]} values, the keys need {d}")
        m = torch.ones(*action.shape[:-1], d, dtype=torch.bool, device=action.device) if mask is None \
            else mask[..., :d].bool()
        mean, std = self._tensors(action.float())
        z = (action[..., :d].float() - mean) / std
        if not bool(torch.isfinite(z[m]).all()):
            raise ValueError("normalize: a valid action entry is not finite")
        out = action.new_zeros(*action.shape[:-1], self.pad, dtype=torch.float32)
        out_mask = torch.zeros(*action.shape[:-1], self.pad, dtype=torch.bool, device=action.device)
        out[..., :d] = torch.where(m, z, 0.0)
        out_mask[..., :d] = m
        return out, out_mask

    def denormalize(self, z: Tensor) -> Tensor:
        """(..., pad) normalised -> (..., dim) raw actions in ``keys`` order."""
        mean, std = self._tensors(z.float())
        return z[..., : self.dim].float() * std + mean

    def split(self, action: Tensor) -> dict[str, Tensor]:
        """(..., dim) raw actions -> {key: (..., d)}."""
        out, i = {}, 0
        for k, d in self.keys:
            out[k] = action[..., i:i + d]
            i += d
        return out

    def to_dict(self) -> dict:
        return {"keys": [[k, d] for k, d in self.keys], "pad": self.pad, "min_std": self.min_std,
                "mean": {k: self.mean[k].tolist() for k, _ in self.keys},
                "std": {k: self.std[k].tolist() for k, _ in self.keys}}

    @classmethod
    def from_dict(cls, d: Mapping) -> ActionNormalizer:
        return cls([tuple(x) for x in d["keys"]], {k: np.asarray(v) for k, v in d["mean"].items()},
                   {k: np.asarray(v) for k, v in d["std"].items()}, pad=int(d.get("pad", PAD_DIM)),
                   min_std=float(d.get("min_std", 1e-6)))


# ---------------------------------------------------------------------------------------------------- video
_RGB2YIQ = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])


@dataclass
class GR1VideoTransform:
    """RoboCasa GR-1 ego view -> the VLA's image (module docstring): content crop (fractions of the frame), a
    ``crop_scale`` crop (random offset in training, centred otherwise), bilinear resize to ``size`` x ``size``,
    colour jitter in training. Input (B, 3, H, W) uint8; output (B, 3, size, size) float in [0, 1]."""

    content_top: float = CONTENT_TOP
    content_height: float = CONTENT_HEIGHT
    crop_scale: float = 0.95
    size: int = 224
    brightness: float = 0.3
    contrast: float = 0.4
    saturation: float = 0.5
    hue: float = 0.08

    def __post_init__(self) -> None:
        if not (0 <= self.content_top < 1 and 0 < self.content_height <= 1 - self.content_top + 1e-9):
            raise ValueError(f"content rows [{self.content_top}, {self.content_top + self.content_height}) must lie "
                             "inside the frame (fractions of its height)")
        if not 0 < self.crop_scale <= 1:
            raise ValueError(f"crop_scale must be in (0, 1], got {self.crop_scale}")

    def to_dict(self) -> dict[str, float | int]:
        """The settings, for a checkpoint's metadata (a policy must crop and resize as training did)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def content_rows(self, H: int) -> tuple[int, int]:
        """(first, end) content rows of an H-row frame, both edges rounded half up (as the embedded suite
        letterboxes its renders: ``gala_exp.envs.gr1_tabletop.letterbox_rows``)."""
        top = int(math.floor(self.content_top * H + 0.5))
        end = int(math.floor((self.content_top + self.content_height) * H + 0.5))
        return top, max(end, top + 1)

    def __call__(self, images: Tensor, *, train: bool, generator: torch.Generator | None = None) -> Tensor:
        if images.ndim != 4 or images.shape[1] != 3 or images.dtype != torch.uint8:
            raise ValueError(f"GR1VideoTransform: images must be uint8 (B, 3, H, W), got {images.dtype} "
                             f"{tuple(images.shape)}")
        B, _, H, W = images.shape
        r0, r1 = self.content_rows(H)
        x = images[:, :, r0:r1].float() / 255.0
        h, w = x.shape[-2:]
        ch, cw = max(1, int(round(self.crop_scale * h))), max(1, int(round(self.crop_scale * w)))
        if train:
            oy = torch.randint(0, h - ch + 1, (B,), generator=generator, device=images.device)
            ox = torch.randint(0, w - cw + 1, (B,), generator=generator, device=images.device)
        else:
            oy = torch.full((B,), (h - ch) // 2, device=images.device)
            ox = torch.full((B,), (w - cw) // 2, device=images.device)
        crops = torch.stack([x[b, :, int(oy[b]):int(oy[b]) + ch, int(ox[b]):int(ox[b]) + cw] for b in range(B)])
        out = torch.nn.functional.interpolate(crops, size=(self.size, self.size), mode="bilinear", antialias=True,
                                              align_corners=False).clamp(0, 1)
        if train:
            out = self.jitter(out, generator)
        return out

    def jitter(self, x: Tensor, generator: torch.Generator | None = None) -> Tensor:
        """Random brightness, contrast, saturation (factors uniform in [1 - s, 1 + s]) and hue (a rotation by
        2 pi u, u uniform in [-hue, hue], of the YIQ chroma plane), per image, in that order; clamped to [0, 1]."""
        B = x.shape[0]

        def factor(s: float) -> Tensor:
            u = torch.rand(B, 1, 1, 1, generator=generator, device=x.device)
            return (1 - s + 2 * s * u).to(x.dtype)

        gray_w = _RGB2YIQ[0].to(x)
        x = (x * factor(self.brightness)).clamp(0, 1)
        mean = (x * gray_w[None, :, None, None]).sum(1, keepdim=True).mean((2, 3), keepdim=True)
        x = (mean + factor(self.contrast) * (x - mean)).clamp(0, 1)
        gray = (x * gray_w[None, :, None, None]).sum(1, keepdim=True)
        x = (gray + factor(self.saturation) * (x - gray)).clamp(0, 1)
        if self.hue > 0:
            theta = (torch.rand(B, generator=generator, device=x.device) * 2 - 1) * self.hue * 2 * math.pi
            M = _RGB2YIQ.to(x)
            yiq = torch.einsum("ij,bjhw->bihw", M, x)
            c, s = torch.cos(theta)[:, None, None], torch.sin(theta)[:, None, None]
            i, q = yiq[:, 1], yiq[:, 2]
            yiq = torch.stack([yiq[:, 0], c * i - s * q, s * i + c * q], dim=1)
            x = torch.einsum("ij,bjhw->bihw", torch.linalg.inv(M), yiq).clamp(0, 1)
        return x


# ---------------------------------------------------------------------------------------------------- batcher
def actions_follow_state(state_keys: Sequence[tuple[str, int]], action_keys: Sequence[tuple[str, int]]) -> bool:
    """Whether the state's first keys are the action keys, in order (the current joints of every commanded part:
    what the copy-the-state baseline and relative chunks subtract, and what a policy adds back)."""
    n = len(action_keys)
    return [tuple(k) for k in state_keys[:n]] == [tuple(k) for k in action_keys]


def embodiment_slots(vocabulary: Sequence[str], slots: int = 32) -> list[int]:
    """The action head's per-embodiment slot of each embodiment of the id vocabulary: GR-1 (``gr1_fourier``) is the
    released checkpoint's 24; the others (which it never saw) take their vocabulary index (*reading*). Two
    embodiments on one slot, or a slot outside [0, slots), is an error."""
    out = [GR1_EMBODIMENT_ID if name == "gr1_fourier" else i for i, name in enumerate(vocabulary)]
    if len(set(out)) != len(out) or any(not 0 <= s < slots for s in out):
        raise ValueError(f"embodiment slots {dict(zip(vocabulary, out))} collide or leave [0, {slots})")
    return out


@dataclass
class Stage2Batcher:
    """The datamodule's batch (``stage="stage2"``: the docs/design.md §3 contract plus ``state`` / ``action`` chunks) ->
    the VLA's inputs (module docstring): the start frame's first view through :class:`GR1VideoTransform`, the state
    through :func:`encode_state`, the action chunk through the :class:`ActionNormalizer`, the instruction text, the
    embodiment's head slot, and ``has_action`` (a sample with any valid action entry; human video has none and
    trains the bridge alone).

    ``state_keys``: (name, dim) of the data config's ``state_groups`` in order (the normaliser holds the action
    keys). ``slots``: :func:`embodiment_slots` of the vocabulary. ``relative``: the chunk is taken relative to the
    current joints (``action - state`` per key; the normaliser is then fitted on such offsets) — a *reading* for
    the CPU scale (the released model predicts absolute targets), needing the state to start with the action keys.
    ``videos``: {embodiment id (the batch's vocabulary index): transform} for embodiments whose frames are not
    framed as ``video``'s (multi-embodiment co-training: a full-frame camera has no letterbox to crop), as GR00T
    keeps one transform per embodiment. A sample without actions (``has_action`` false) has no state either: its
    ``state_mask`` is cleared (another embodiment's state is not in ``state_keys``' layout, and the action head
    that would read it adds no loss for the sample).
    """

    state_keys: list[tuple[str, int]]
    normalizer: ActionNormalizer
    slots: list[int]
    video: GR1VideoTransform = field(default_factory=GR1VideoTransform)
    view: int = 0
    relative: bool = False
    videos: dict[int, GR1VideoTransform] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.relative and not self.actions_follow_state():
            raise ValueError(f"Stage2Batcher: relative actions need the state to start with the action keys "
                             f"{self.normalizer.keys}, got state keys {self.state_keys}")
        self.videos = {int(k): v for k, v in dict(self.videos).items()}
        bad = [k for k in self.videos if not 0 <= k < len(self.slots)]
        if bad:
            raise ValueError(f"Stage2Batcher: videos for embodiment ids {bad} outside the vocabulary "
                             f"(0..{len(self.slots) - 1})")
        sizes = {v.size for v in self.videos.values()} - {self.video.size}
        if sizes:
            raise ValueError(f"Stage2Batcher: every embodiment's frames must come out at {self.video.size} px "
                             f"(one image size per batch), got {sorted(sizes)}")

    def frames(self, images: Tensor, ids: Tensor, *, train: bool,
               generator: torch.Generator | None = None) -> Tensor:
        """(B, 3, H, W) uint8 start frames of embodiments ``ids`` -> (B, 3, S, S) in [0, 1], each through its
        embodiment's transform (``videos``, else ``video``); one call per transform in the batch, in the order
        of the transforms' first samples (a batch of one embodiment draws exactly what ``video`` alone draws)."""
        if not self.videos:
            return self.video(images, train=train, generator=generator)
        groups: dict[int, tuple[GR1VideoTransform, list[int]]] = {}  # by transform object, first seen first
        for b, e in enumerate(ids.tolist()):
            transform = self.videos.get(int(e), self.video)
            groups.setdefault(id(transform), (transform, []))[1].append(b)
        out = None
        for transform, members in groups.values():
            idx = torch.as_tensor(members, device=images.device)
            y = transform(images[idx], train=train, generator=generator)
            if out is None:
                out = y.new_empty(images.shape[0], *y.shape[1:])
            out[idx] = y
        return out

    def actions_follow_state(self) -> bool:
        return actions_follow_state(self.state_keys, self.normalizer.keys)

    def __call__(self, batch: Mapping, *, train: bool, generator: torch.Generator | None = None) -> dict:
        for k in ("image", "image_mask", "state", "state_mask", "action", "action_mask", "embodiment", "language"):
            if k not in batch:
                raise KeyError(f"Stage2Batcher: the batch has no {k!r} (a stage-2 datamodule batch is needed)")
        image = batch["image"]
        if image.ndim != 6:
            raise ValueError(f"Stage2Batcher: image must be (B, 2, V, 3, H, W), got {tuple(image.shape)}")
        if not bool(batch["image_mask"][:, self.view].all()):
            raise ValueError(f"Stage2Batcher: some samples have no view {self.view} (the ego view)")
        chunk, chunk_mask = batch["action"], batch["action_mask"]
        has_action = chunk_mask.flatten(1).any(1)
        # a sample without actions has no state for the action head (class docstring)
        state, state_mask = encode_state(batch["state"], batch["state_mask"].bool() & has_action[:, None],
                                         self.state_keys)
        d = self.normalizer.dim
        if self.relative:  # the chunk minus the current joints, per key (valid where both are)
            now = batch["state"][:, None, :d].to(chunk.dtype)
            ok = batch["state_mask"][:, None, :d].bool() & chunk_mask[..., :d].bool()
            chunk, chunk_mask = chunk.clone(), chunk_mask.clone()
            chunk[..., :d] = torch.where(ok, chunk[..., :d] - now, 0.0)
            chunk_mask[..., :d] = ok
        action, action_mask = self.normalizer.normalize(chunk, chunk_mask)
        ids = batch["embodiment"].long()
        slots = torch.as_tensor(self.slots, device=ids.device)
        if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= len(self.slots)):
            raise ValueError(f"Stage2Batcher: embodiment ids {sorted(set(ids.tolist()))} outside the vocabulary")
        frames = self.frames(image[:, 0, self.view], ids, train=train, generator=generator)  # (B, 3, S, S), [0, 1]
        out = {"image": (frames * 255).round_().clamp_(0, 255).to(torch.uint8).permute(0, 2, 3, 1).contiguous(),
               "language": [instruction_text(t) for t in batch["language"]],
               "state": state, "state_mask": state_mask, "action": action, "action_mask": action_mask,
               "embodiment_id": slots[ids], "has_action": action_mask.flatten(1).any(1)}
        if self.actions_follow_state():
            # the copy-the-current-state baseline (absolute joint targets = where the joints are now; relative: a
            # zero offset), normalised
            T = batch["action"].shape[1]
            now = batch["state"][:, None, :d].expand(-1, T, -1)
            ok = batch["state_mask"][:, None, :d].expand(-1, T, -1) & batch["action_mask"][..., :d].bool()
            hold = torch.zeros_like(now) if self.relative else torch.where(ok, now, 0.0)
            out["copy_action"], _ = self.normalizer.normalize(hold, ok)
        return out
