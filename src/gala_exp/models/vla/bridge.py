"""Bridge tokens (App. E-b, Table VII; docs/design.md §10): N special tokens after the prompt whose last hidden states
predict the frozen stage-1 tokenizer's code indices.

::

    prompt (chat template, generation prompt on) + <|bridge_0|> ... <|bridge_{N-1}|>, left-padded
      -> the bridge tokens are the last N positions of every row
    hidden (B, N, D) ── per stream s: its tokens -> the head of its codebook (LN -> Linear D->D -> GELU -> Linear D->K)
                      ── cross-entropy against the stage-1 code indices, masked where a code is absent (-1)

The **bridge spec** is read off the stage-1 model (:func:`bridge_spec`): its streams, in order, with their token
counts and codebook sizes. GALA: visual 4 (K = 16) + geometric 4 (K = 8) = Table VII's 8 supervised tokens
(*reading*: App. E-b's "four supervised latent action tokens" read as four per branch); w/o PC: visual 4;
METIS / Native Kinematics: visual 4 + 4 per hand; OPFA: w/o PC's visual 4 (``visual_model``) + OPFA's goal-frame
codes per hand (8 each). :func:`code_targets` / :class:`BridgeTargets` give the (B, N) indices from the model's
``tokenize``.

Only the bridge rows of the input embedding train (:func:`zero_frozen_rows_` on the gradient the optimiser is
about to read, ``VLAModule.on_before_optimizer_step``; the module also keeps the matrix out of weight decay's
reach, see ``VLAModule.param_groups``); the rows are ids [len(tokenizer) - N,
len(tokenizer)): the tokens are added last, and the embedding is never resized (151,936 rows exceed Qwen's
tokenizer).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from gala_exp.models import methods

__all__ = ["BRIDGE_HEAD_MODES", "BridgeHeads", "BridgeSpec", "BridgeStream", "BridgeTargets", "CodeHistogram",
           "add_bridge_tokens", "bridge_spec", "bridge_token_names", "code_targets", "zero_frozen_rows_"]

BRIDGE_HEAD_MODES = ("per_codebook", "single")
_HANDS = ("left", "right")


@dataclass(frozen=True)
class BridgeStream:
    """One supervised code stream: ``num_tokens`` bridge tokens predicting codes of a codebook of
    ``codebook_size``; streams naming the same ``codebook`` share its head."""

    name: str
    num_tokens: int
    codebook_size: int
    codebook: str

    def __post_init__(self) -> None:
        if self.num_tokens < 1 or self.codebook_size < 1:
            raise ValueError(f"bridge stream {self.name!r} needs >= 1 token and >= 1 code, got {self.num_tokens} "
                             f"tokens, {self.codebook_size} codes")


@dataclass(frozen=True)
class BridgeSpec:
    """The bridge's streams, in token order."""

    streams: tuple[BridgeStream, ...]

    def __post_init__(self) -> None:
        names = [s.name for s in self.streams]
        if len(set(names)) != len(names):
            raise ValueError(f"bridge stream names repeat: {names}")
        sizes: dict[str, int] = {}
        for s in self.streams:
            if sizes.setdefault(s.codebook, s.codebook_size) != s.codebook_size:
                raise ValueError(f"codebook {s.codebook!r} has two sizes in the bridge spec: "
                                 f"{sizes[s.codebook]} and {s.codebook_size}")

    @property
    def num_tokens(self) -> int:
        return sum(s.num_tokens for s in self.streams)

    def codebooks(self) -> dict[str, int]:
        """{codebook: size} in order of first use."""
        out: dict[str, int] = {}
        for s in self.streams:
            out.setdefault(s.codebook, s.codebook_size)
        return out

    def slices(self) -> dict[str, slice]:
        """{stream: its token positions among the N bridge tokens}."""
        out, start = {}, 0
        for s in self.streams:
            out[s.name] = slice(start, start + s.num_tokens)
            start += s.num_tokens
        return out

    def to_list(self) -> list[dict[str, Any]]:
        return [asdict(s) for s in self.streams]

    @classmethod
    def from_list(cls, streams: Sequence[Mapping[str, Any]]) -> BridgeSpec:
        out = []
        for s in streams:
            s = dict(s)
            s.setdefault("codebook", s["name"].split("_")[0])
            unknown = set(s) - {"name", "num_tokens", "codebook_size", "codebook"}
            if unknown:
                raise ValueError(f"unknown bridge stream key(s) {sorted(unknown)} in {s}")
            out.append(BridgeStream(str(s["name"]), int(s["num_tokens"]), int(s["codebook_size"]),
                                    str(s["codebook"])))
        return cls(tuple(out))

    def check_matches(self, expected: BridgeSpec, *, what: str = "the bridge config") -> None:
        """Raise ValueError unless ``expected`` has exactly these streams (the configured N and targets must be the
        tokenizer's)."""
        if expected.streams != self.streams:
            mine = [(s.name, s.num_tokens, s.codebook_size) for s in self.streams]
            theirs = [(s.name, s.num_tokens, s.codebook_size) for s in expected.streams]
            raise ValueError(f"{what} names streams {theirs} (N = {expected.num_tokens}) but the stage-1 tokenizer "
                             f"gives {mine} (N = {self.num_tokens})")


def _geometry(model: nn.Module) -> str:
    geometry = getattr(model, "geometry", None)
    name = getattr(geometry, "name", None)
    if name is None or not callable(getattr(model, "tokenize", None)):
        raise TypeError(f"a stage-1 tokenizer is a LatentActionModule (tokenize(), geometry.name); got "
                        f"{type(model).__name__}")
    return name


def _layout(geometry: str) -> str:
    """The geometric stream layout of a stage-1 geometry variant (the method registry's ``streams``)."""
    try:
        return methods.by_geometry(geometry).streams
    except KeyError:
        raise ValueError(f"no bridge reading for stage-1 geometry {geometry!r}") from None


def _has_visual(model: nn.Module) -> bool:
    return getattr(model, "visual_codebook", None) is not None


def bridge_spec(stage1_model: nn.Module, visual_model: nn.Module | None = None) -> BridgeSpec:
    """The bridge streams of a stage-1 model (module docstring). ``visual_model`` supplies the visual codes of a
    model without a visual branch (OPFA: GALA w/o PC's); giving one to a model with its own is an error."""
    geometry = _geometry(stage1_model)
    layout = _layout(geometry)
    streams: list[BridgeStream] = []
    if visual_model is not None:
        if _has_visual(stage1_model):
            raise ValueError(f"the stage-1 model ({geometry!r}) has its own visual latent; visual_model must be None")
        if _geometry(visual_model) and not _has_visual(visual_model):
            raise ValueError("visual_model has no visual latent")
    source = visual_model if visual_model is not None else stage1_model
    if _has_visual(source):
        q = source.latent_spec()["visual"][0]
        streams.append(BridgeStream("visual", q, int(source.visual_codebook.num_codes), "visual"))
    elif methods.by_geometry(geometry).visual_partner is not None:
        partner = methods.by_geometry(geometry).visual_partner
        raise ValueError(f"{geometry!r} has no visual latent: pass visual_model (App. B pairs it with {partner}'s, "
                         "bridge.visual_stage1 in the config)")
    if layout != "none":
        k = int(stage1_model.geometric_codebook.num_codes)
        spec = stage1_model.latent_spec()
        if layout == "shared":
            streams.append(BridgeStream("geometric", spec["geometric"][0], k, "geometric"))
        elif layout == "per_hand":
            streams += [BridgeStream(f"geometric_{h}", spec[h][0], k, "geometric") for h in _HANDS]
        else:  # per_frame: the goal frame's codes per hand
            t = int(stage1_model.geometry.sizes.point_tokens)
            streams += [BridgeStream(f"geometric_{h}", t, k, "geometric") for h in _HANDS]
    if not streams:
        raise ValueError(f"stage-1 model ({geometry!r}) gives no code stream to supervise")
    return BridgeSpec(tuple(streams))


def _stream_codes(geometry: str, tokens: Mapping[str, Tensor], B: int) -> dict[str, Tensor]:
    """The per-stream (B, n) code indices in a stage-1 ``tokenize`` output."""
    out: dict[str, Tensor] = {}
    if "visual" in tokens:
        out["visual"] = tokens["visual"]
    layout = _layout(geometry)
    if layout == "none":
        return out
    g = tokens.get("geometric")
    if g is None:
        raise KeyError(f"the stage-1 tokenizer ({geometry!r}) returned no 'geometric' codes")
    if layout == "shared":
        out["geometric"] = g
    elif layout == "per_hand":
        if g.ndim != 3 or g.shape[1] != 2:
            raise ValueError(f"{geometry!r} codes must be (B, 2, Q), got {tuple(g.shape)}")
        out.update({f"geometric_{h}": g[:, i] for i, h in enumerate(_HANDS)})
    elif layout == "per_frame":
        if g.ndim != 4 or g.shape[1:3] != (2, 2):
            raise ValueError(f"{geometry!r} codes must be (B, 2, 2, T) (start|goal, left|right), got {tuple(g.shape)}")
        out.update({f"geometric_{h}": g[:, 1, i] for i, h in enumerate(_HANDS)})  # the goal frame's codes
    return out


def code_targets(batch: Mapping[str, Any], stage1_model: nn.Module, visual_model: nn.Module | None = None,
                 spec: BridgeSpec | None = None) -> Tensor:
    """(B, N) int64 code indices of a stage-1 batch (docs/design.md §3), stream after stream as in ``spec`` (default:
    :func:`bridge_spec`); -1 where a code is absent (no valid hand / geometry). Stream shapes or code ranges
    that do not fit the spec are errors."""
    spec = spec or bridge_spec(stage1_model, visual_model)
    geometry = _geometry(stage1_model)
    codes = _stream_codes(geometry, stage1_model.tokenize(batch), 0)
    if visual_model is not None:
        codes["visual"] = visual_model.tokenize(batch)["visual"]
    names = [s.name for s in spec.streams]
    if sorted(codes) != sorted(names):
        raise ValueError(f"the stage-1 tokenizer gives streams {sorted(codes)}, the bridge spec {names}")
    B = next(iter(codes.values())).shape[0]
    cols = []
    for s in spec.streams:
        c = codes[s.name]
        if c.shape != (B, s.num_tokens):
            raise ValueError(f"stream {s.name!r}: the tokenizer gives codes {tuple(c.shape)}, the bridge spec "
                             f"({B}, {s.num_tokens})")
        if bool(((c < -1) | (c >= s.codebook_size)).any()):
            raise ValueError(f"stream {s.name!r}: codes outside [-1, {s.codebook_size})")
        cols.append(c.long())
    return torch.cat(cols, dim=1)


class BridgeTargets:
    """A frozen stage-1 tokenizer (and optional visual model) bound to its bridge spec: ``targets(batch)`` ->
    (B, N) int64 (:func:`code_targets`). Not an ``nn.Module``: the tokenizer is no part of the VLA's weights."""

    def __init__(self, stage1_model: nn.Module, visual_model: nn.Module | None = None) -> None:
        self.models = [m for m in (stage1_model, visual_model) if m is not None]
        for m in self.models:
            m.requires_grad_(False).eval()
        self.stage1_model, self.visual_model = stage1_model, visual_model
        self.spec = bridge_spec(stage1_model, visual_model)

    def to(self, device: torch.device | str) -> BridgeTargets:
        for m in self.models:
            m.to(device)
        return self

    def __call__(self, batch: Mapping[str, Any]) -> Tensor:
        for m in self.models:
            m.eval()
        return code_targets(batch, self.stage1_model, self.visual_model, self.spec)


class CodeHistogram:
    """Counts of each bridge token position's code over a split (absent codes, -1, not counted): the majority-code
    and chance baselines of the bridge accuracy."""

    def __init__(self, spec: BridgeSpec) -> None:
        self.sizes = [s.codebook_size for s in spec.streams for _ in range(s.num_tokens)]
        self.counts = torch.zeros(len(self.sizes), max(self.sizes, default=1), dtype=torch.long)

    def update(self, codes: Tensor) -> None:
        """codes (B, N) int64, -1 absent."""
        codes = codes.detach().cpu()
        if codes.ndim != 2 or codes.shape[1] != len(self.sizes):
            raise ValueError(f"codes must be (B, {len(self.sizes)}), got {tuple(codes.shape)}")
        K = self.counts.shape[1]
        for j in range(codes.shape[1]):
            c = codes[:, j]
            self.counts[j] += torch.bincount(c[c >= 0], minlength=K)[:K]

    @property
    def total(self) -> int:
        return int(self.counts.sum())

    def majority_accuracy(self) -> float:
        """Accuracy of predicting each position's most frequent code."""
        return float(self.counts.max(1).values.sum()) / max(self.total, 1)

    def chance_accuracy(self) -> float:
        """Accuracy of a uniform guess over each position's codebook, weighted by the present codes."""
        return sum(float(h.sum()) / k for h, k in zip(self.counts, self.sizes)) / max(self.total, 1)


def bridge_token_names(n: int) -> list[str]:
    return [f"<|bridge_{i}|>" for i in range(n)]


def add_bridge_tokens(tokenizer, n: int) -> tuple[int, int]:
    """Add ``<|bridge_0|>`` .. ``<|bridge_{n-1}|>`` as special tokens (once) -> their id range [start, end), which
    must be the last n ids of the tokenizer (so the rows to train are [len(tokenizer) - n, len(tokenizer)))."""
    names = bridge_token_names(n)
    vocab = tokenizer.get_vocab()
    new = [t for t in names if t not in vocab]
    if new and len(new) != n:
        raise ValueError(f"the tokenizer already has some bridge tokens but not all of {names}")
    if new:
        from tokenizers import AddedToken

        tokenizer.add_tokens([AddedToken(t, special=True, normalized=False) for t in names], special_tokens=True)
    ids = tokenizer.convert_tokens_to_ids(names)
    start, end = len(tokenizer) - n, len(tokenizer)
    if ids != list(range(start, end)):
        raise ValueError(f"bridge token ids {ids} are not the last {n} ids [{start}, {end}) of the tokenizer")
    return start, end


def zero_frozen_rows_(grad: Tensor, start: int, end: int, shape: tuple[int, int], flat_offset: int = 0) -> Tensor:
    """In place: zero the gradient of every row of a (V, D) embedding outside the bridge rows [start, end).

    ``grad`` is the full (V, D) gradient (one process, DDP: the all-reduced gradient the optimiser reads), or a
    1-D slice of the row-major flattened (V, D) gradient whose first entry is flat index ``flat_offset`` (FSDP's
    sharded view of an original parameter, ``use_orig_params``; an empty slice on a rank without it). Applied to the
    gradient right before the optimiser step, so it holds whichever way the strategy wraps the parameter."""
    V, D = (int(x) for x in shape)
    if not 0 <= start < end <= V:
        raise ValueError(f"bridge rows [{start}, {end}) do not fit an embedding of {V} rows")
    if tuple(grad.shape) == (V, D):
        grad[:start].zero_()
        grad[end:].zero_()
        return grad
    if grad.ndim == 1 and 0 <= flat_offset and flat_offset + grad.numel() <= V * D:
        lo = min(max(start * D - flat_offset, 0), grad.numel())
        hi = min(max(end * D - flat_offset, lo), grad.numel())
        grad[:lo].zero_()
        grad[hi:].zero_()
        return grad
    raise ValueError(f"cannot map a gradient of shape {tuple(grad.shape)} (flat offset {flat_offset}) onto the rows "
                     f"of a ({V}, {D}) embedding; refusing to let every embedding row train")


def _head(dim: int, hidden: int, codes: int) -> nn.Sequential:
    return nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, codes))


class BridgeHeads(nn.Module):
    """The bridge's code predictors (``bridge_ce_predictors``).

    ``per_codebook`` (default): one LayerNorm-Linear-GELU-Linear head per codebook, K = that codebook's size,
    shared by the codebook's tokens. ``single`` (the released model): one head of ``single_codebook_size`` (128)
    outputs for every token; *reading*: each codebook's codes are offset by the sizes of the codebooks before it
    (visual 0-15, geometric 16-23), so one softmax tells them apart.
    """

    def __init__(self, spec: BridgeSpec, dim: int, *, mode: str = "per_codebook", hidden: int | None = None,
                 single_codebook_size: int = 128) -> None:
        super().__init__()
        if mode not in BRIDGE_HEAD_MODES:
            raise ValueError(f"bridge head mode must be one of {BRIDGE_HEAD_MODES}, got {mode!r}")
        self.spec, self.mode = spec, mode
        hidden = hidden or dim
        books = spec.codebooks()
        if mode == "single":
            total = sum(books.values())
            if single_codebook_size < total:
                raise ValueError(f"the single bridge head has {single_codebook_size} outputs but the codebooks need "
                                 f"{total} ({books})")
            self.heads = nn.ModuleDict({"all": _head(dim, hidden, single_codebook_size)})
            offsets, o = {}, 0
            for name, k in books.items():
                offsets[name], o = o, o + k
            self.offsets = offsets
        else:
            self.heads = nn.ModuleDict({name: _head(dim, hidden, k) for name, k in books.items()})
            self.offsets = dict.fromkeys(books, 0)

    def logits(self, hidden: Tensor) -> dict[str, Tensor]:
        """hidden (B, N, D) -> {stream: (B, n, K_head)}."""
        N = self.spec.num_tokens
        if hidden.ndim != 3 or hidden.shape[1] != N:
            raise ValueError(f"bridge hidden states must be (B, {N}, D), got {tuple(hidden.shape)}")
        out = {}
        for s in self.spec.streams:
            head = self.heads["all" if self.mode == "single" else s.codebook]
            out[s.name] = head(hidden[:, self.spec.slices()[s.name]])
        return out

    def forward(self, hidden: Tensor, targets: Tensor) -> dict[str, Tensor]:
        """hidden (B, N, D), targets (B, N) int64 (-1 absent) -> ``loss`` (mean cross-entropy over present codes;
        0 when none is present), ``accuracy`` and per-stream ``accuracy/<stream>`` (NaN-free: 0 without codes),
        ``count`` (present codes). A bridge without streams (the VLA without latent actions) has no heads: its loss
        is an exact 0 and its count 0."""
        B, N = hidden.shape[0], self.spec.num_tokens
        if targets.shape != (B, N) or targets.dtype != torch.long:
            raise ValueError(f"code_targets must be ({B}, {N}) int64, got {targets.dtype} {tuple(targets.shape)}")
        if not self.spec.streams:
            zero = hidden.new_zeros((), dtype=torch.float32)
            return {"loss": zero, "accuracy": zero, "count": targets.new_zeros(())}
        logits = self.logits(hidden)
        losses, correct, counts, out = [], [], [], {}
        for s in self.spec.streams:
            t = targets[:, self.spec.slices()[s.name]]
            if bool(((t < -1) | (t >= s.codebook_size)).any()):
                raise ValueError(f"code_targets of stream {s.name!r} outside [-1, {s.codebook_size})")
            valid = t >= 0
            shifted = torch.where(valid, t + self.offsets[s.codebook], torch.full_like(t, -100))
            lg = logits[s.name].float()
            losses.append(F.cross_entropy(lg.flatten(0, 1), shifted.flatten(), ignore_index=-100, reduction="sum"))
            hit = ((lg.argmax(-1) == shifted) & valid).sum()
            n = valid.sum()
            correct.append(hit)
            counts.append(n)
            out[f"accuracy/{s.name}"] = hit.float() / n.clamp_min(1).float()
        count = torch.stack(counts).sum()
        out["loss"] = torch.stack(losses).sum() / count.clamp_min(1).float()
        out["accuracy"] = torch.stack(correct).sum().float() / count.clamp_min(1).float()
        out["count"] = count
        return out
