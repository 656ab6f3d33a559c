"""The model zoo (DESIGN §10): ``zoo/<arch>.<tag>.yaml`` cards, safetensors weights, strict hash-checked loading.

::

    zoo/
      gala.mini.yaml              the card: what built it (overrides + resolved model config), data, weights hash,
      gala.mini.safetensors       metrics with evaluator and protocol, license; the weights (state dict, normaliser
                                  statistics included: they are buffers)

    load("gala.mini")
      card ──► weights file, local only (never downloaded) ──► size, then sha256 of the bytes ──► safetensors
      card.config.resolved ──► hydra.utils.instantiate ──► keys and shapes checked ──► load_state_dict(strict) ──► eval

Names are ``arch.tag`` (timm's convention): the architecture (a ``conf/model`` option: ``gala``, ``gala_wo_pc``,
``opfa``, ``metis``, ``native_kinematics``), then the recipe and data that made the weights (``mini``: stage 1 on
the embedded mini corpus). The registry is explicit: the cards in the zoo directory, nothing discovered elsewhere;
an unknown name fails with the closest known names.

Every check happens before anything is built or loaded: a wrong size or hash fails before the weights are parsed,
and a state dict whose keys or shapes do not fit the model fails before any tensor is copied, so a caller never
holds a half-loaded model (``load_state_dict(strict=True)`` alone copies the matching tensors before it raises).

One command rebuilds an entry (trains, evaluates, publishes; see ``zoo/README.md``)::

    python run.py experiment=zoo_publish model=gala

The zoo directory is ``$GALA_ZOO`` if set, else ``zoo/`` at the repository root. CLI::

    python -m gala_exp.zoo list            # name, arch, data, size, key metrics, license
    python -m gala_exp.zoo verify [NAME]   # every card's (or one card's) weights hash; exit status 1 on a failure
    python -m gala_exp.zoo show NAME       # the card, where its weights are, whether they verify
"""

from __future__ import annotations

import argparse
import builtins
import difflib
import hashlib
import logging
import math
import os
import re
import sys
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import yaml

if TYPE_CHECKING:  # torch, hydra and safetensors load lazily: `python -m gala_exp.zoo list` stays fast
    import torch
    from omegaconf import DictConfig

log = logging.getLogger(__name__)

__all__ = [
    "CARD_VERSION", "Card", "CardError", "IntegrityError", "Metric", "ModelConfig", "StateDictMismatchError",
    "UnknownEntryError", "Weights", "WeightsNotFoundError", "build", "card", "check_state_dict", "list",
    "load", "load_state_dict_strict", "main", "publish", "publish_task", "verify", "weights_path", "zoo_root",
]

#: Card schema version written by :func:`publish`; a card from a newer schema is refused, not half-read.
CARD_VERSION = 1
WEIGHTS_FORMAT = "safetensors"
#: Metrics the ``list`` table shows first, when a card has them (the collapse diagnostics of DESIGN §7).
KEY_METRICS = ("chamfer_pred", "chamfer_shuffled", "keypoints_pred", "native_pred", "visual_pred",
               "pos_err_m", "rot_err_deg", "finger_err_rad")

_ARCH = re.compile(r"^[a-z][a-z0-9_]*$")
_TAG = re.compile(r"^[a-z0-9][a-z0-9_\-]*(\.[a-z0-9][a-z0-9_\-]*)*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_REPO_ROOT = Path(__file__).resolve().parents[2]  # src/gala_exp/zoo.py -> the checkout (editable install)
#: What a card's code_version vouches for: uncommitted changes here make it ``<sha>-dirty``.
CODE_PATHS: tuple[str, ...] = ("src", "conf", "run.py", "pyproject.toml")
_LIST_LIMIT = 12  # names shown per category in a mismatch message


# ---------------------------------------------------------------------------------------------------- errors
class UnknownEntryError(KeyError):
    """A name that is not in the zoo; the message lists the closest names."""

    def __str__(self) -> str:  # KeyError would print the repr of the whole message
        return str(self.args[0]) if self.args else ""


class CardError(ValueError):
    """A card that is malformed: missing or ill-typed fields, unresolved config, a newer schema."""


class IntegrityError(ValueError):
    """The weights file is not the one the card describes (size or sha256)."""


class WeightsNotFoundError(FileNotFoundError):
    """The card's weights are not on this machine (the zoo never downloads them)."""


class StateDictMismatchError(ValueError):
    """The weights do not fit the model the card's config builds (missing / unexpected keys, shapes)."""


# ---------------------------------------------------------------------------------------------------- the card
def _freeze(value: Any) -> Any:
    """Plain YAML data -> read-only views (mappings) and tuples (sequences), recursively."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): _freeze(v) for k, v in value.items()})
    if isinstance(value, (builtins.list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """Inverse of :func:`_freeze`: plain dicts and lists again (for YAML and hydra.utils.instantiate)."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


@dataclass(frozen=True)
class Weights:
    """Where the state dict is and what it must hash to. ``file`` is relative to the zoo directory; ``url`` and
    ``hub_id`` only say where a missing file can be fetched from by hand."""

    file: str
    sha256: str
    size: int
    format: str = WEIGHTS_FORMAT
    url: str | None = None
    hub_id: str | None = None


@dataclass(frozen=True)
class Metric:
    """One measured number: what (``name``), how (``evaluator`` + ``protocol``), on what (``split``, ``seeds``)."""

    name: str
    value: float
    evaluator: str
    protocol: str
    seeds: tuple[int, ...]
    split: str


@dataclass(frozen=True)
class ModelConfig:
    """``overrides``: the Hydra command-line overrides that built the entry (``python run.py <overrides>``);
    ``resolved``: the model config node with every interpolation resolved (what ``instantiate`` builds)."""

    overrides: tuple[str, ...]
    resolved: Mapping[str, Any]


@dataclass(frozen=True)
class Card:
    """A zoo entry (timm's PretrainedCfg + LeRobot's self-describing checkpoint). Read-only: nested mappings are
    ``MappingProxyType`` views and lists are tuples; :meth:`to_dict` gives plain, editable data."""

    name: str
    description: str
    arch: str
    tag: str
    config: ModelConfig
    weights: Weights
    data: Mapping[str, Any]
    code_version: str
    metrics: tuple[Metric, ...]
    license: str
    paper: str | None = None
    notes: str | None = None
    card_version: int = CARD_VERSION
    path: Path | None = field(default=None, compare=False)  # the card file it was read from, if any

    def metric(self, name: str, split: str | None = None) -> Metric:
        """The metric called ``name`` (on ``split``); KeyError listing the card's metrics otherwise."""
        for m in self.metrics:
            if m.name == name and (split is None or m.split == split):
                return m
        raise KeyError(f"zoo entry {self.name!r} has no metric {name!r}" + (f" on split {split!r}" if split else "")
                       + f"; it has {[m.name for m in self.metrics]}")

    def to_dict(self) -> dict[str, Any]:
        """Plain data in the card file's field order (optional fields only when set)."""
        out: dict[str, Any] = {
            "card_version": self.card_version, "name": self.name, "description": self.description,
            "arch": self.arch, "tag": self.tag,
            "config": {"overrides": builtins.list(self.config.overrides), "resolved": _thaw(self.config.resolved)},
            "weights": {k: v for k, v in (("file", self.weights.file), ("url", self.weights.url),
                                          ("hub_id", self.weights.hub_id), ("sha256", self.weights.sha256),
                                          ("size", self.weights.size), ("format", self.weights.format))
                        if v is not None},
            "data": _thaw(self.data),
            "code_version": self.code_version,
            "metrics": [{"name": m.name, "value": m.value, "evaluator": m.evaluator, "protocol": m.protocol,
                         "seeds": builtins.list(m.seeds), "split": m.split} for m in self.metrics],
            "license": self.license,
        }
        if self.paper is not None:
            out["paper"] = self.paper
        if self.notes is not None:
            out["notes"] = self.notes
        return out

    @classmethod
    def from_dict(cls, raw: Any, *, source: str = "<card>", stem: str | None = None,
                  path: Path | None = None) -> Card:
        """Validate plain card data; one :class:`CardError` lists every problem (missing fields by their path)."""
        return _parse_card(raw, source=source, stem=stem, path=path)


_REQUIRED = ("name", "description", "arch", "tag", "config", "weights", "data", "code_version", "metrics",
             "license")
_OPTIONAL = ("paper", "notes", "card_version")
_WEIGHTS_REQUIRED = ("file", "sha256", "size", "format")
_WEIGHTS_OPTIONAL = ("url", "hub_id")
_DATA_REQUIRED = ("dataset", "seed", "steps")
_METRIC_REQUIRED = ("name", "value", "evaluator", "protocol", "seeds", "split")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _unresolved(value: Any, where: str) -> builtins.list[str]:
    """Paths inside ``value`` that still hold an interpolation (``${...}``)."""
    if isinstance(value, Mapping):
        return [p for k, v in value.items() for p in _unresolved(v, f"{where}.{k}")]
    if isinstance(value, (builtins.list, tuple)):
        return [p for i, v in enumerate(value) for p in _unresolved(v, f"{where}[{i}]")]
    return [where] if isinstance(value, str) and "${" in value else []


def _parse_card(raw: Any, *, source: str, stem: str | None, path: Path | None) -> Card:
    if not isinstance(raw, Mapping):
        raise CardError(f"zoo card {source}: expected a mapping of fields, got {type(raw).__name__}")
    problems: builtins.list[str] = []
    missing = [k for k in _REQUIRED if raw.get(k) is None]
    unknown = sorted(set(raw) - set(_REQUIRED) - set(_OPTIONAL))
    if unknown:
        problems.append(f"unknown field(s) {unknown} (known: {[*_REQUIRED, *_OPTIONAL]})")

    version = raw.get("card_version", CARD_VERSION)
    if not _is_int(version) or not 1 <= version <= CARD_VERSION:
        problems.append(f"card_version {version!r} is not one this code reads (1..{CARD_VERSION}); update gala_exp")

    def text(value: Any, where: str) -> None:
        if value is not None and (not isinstance(value, str) or not value.strip()):
            problems.append(f"{where} must be a non-empty string, got {value!r}")

    for key in ("name", "description", "arch", "tag", "code_version", "license", "paper", "notes"):
        text(raw.get(key), key)
    name, arch, tag = raw.get("name"), raw.get("arch"), raw.get("tag")
    if isinstance(name, str) and stem is not None and name != stem:
        problems.append(f"name {name!r} must equal the file name's stem {stem!r}")
    if isinstance(arch, str) and not _ARCH.match(arch):
        problems.append(f"arch {arch!r} must match {_ARCH.pattern}")
    if isinstance(tag, str) and not _TAG.match(tag):
        problems.append(f"tag {tag!r} must match {_TAG.pattern}")
    if all(isinstance(x, str) for x in (name, arch, tag)) and name != f"{arch}.{tag}":
        problems.append(f"name {name!r} must be '<arch>.<tag>' = {arch + '.' + tag!r}")

    config = raw.get("config")
    if config is not None:
        if not isinstance(config, Mapping):
            problems.append(f"config must be a mapping with overrides and resolved, got {type(config).__name__}")
        else:
            missing += [f"config.{k}" for k in ("overrides", "resolved") if config.get(k) is None]
            ov, res = config.get("overrides"), config.get("resolved")
            if ov is not None and (not isinstance(ov, (builtins.list, tuple))
                                   or not all(isinstance(o, str) for o in ov)):
                problems.append(f"config.overrides must be a list of strings, got {ov!r}")
            if res is not None:
                if not isinstance(res, Mapping) or "_target_" not in res:
                    problems.append("config.resolved must be a model config node with a _target_")
                bad = _unresolved(res, "config.resolved")
                if bad:
                    problems.append(f"config.resolved must be fully resolved; interpolations left at {bad[:5]}")

    weights = raw.get("weights")
    if weights is not None:
        if not isinstance(weights, Mapping):
            problems.append(f"weights must be a mapping, got {type(weights).__name__}")
        else:
            missing += [f"weights.{k}" for k in _WEIGHTS_REQUIRED if weights.get(k) is None]
            extra = sorted(set(weights) - set(_WEIGHTS_REQUIRED) - set(_WEIGHTS_OPTIONAL))
            if extra:
                problems.append(f"unknown weights field(s) {extra}")
            f, sha, size, fmt = (weights.get(k) for k in ("file", "sha256", "size", "format"))
            if f is not None:
                p = Path(str(f))
                if not isinstance(f, str) or p.is_absolute() or ".." in p.parts:
                    problems.append(f"weights.file {f!r} must be a path relative to the zoo directory, inside it")
            if sha is not None and (not isinstance(sha, str) or not _SHA256.match(sha)):
                problems.append(f"weights.sha256 must be 64 lowercase hex digits, got {sha!r}")
            if size is not None and (not _is_int(size) or size <= 0):
                problems.append(f"weights.size must be a positive number of bytes, got {size!r}")
            if fmt is not None and fmt != WEIGHTS_FORMAT:
                problems.append(f"weights.format must be {WEIGHTS_FORMAT!r}, got {fmt!r}")
            for k in _WEIGHTS_OPTIONAL:
                text(weights.get(k), f"weights.{k}")

    data = raw.get("data")
    if data is not None:
        if not isinstance(data, Mapping):
            problems.append(f"data must be a mapping, got {type(data).__name__}")
        else:
            missing += [f"data.{k}" for k in _DATA_REQUIRED if data.get(k) is None]
            for k in ("seed", "steps"):
                if data.get(k) is not None and (not _is_int(data[k]) or data[k] < 0):
                    problems.append(f"data.{k} must be an integer >= 0, got {data[k]!r}")

    metrics = raw.get("metrics")
    parsed_metrics: builtins.list[Metric] = []
    if metrics is not None:
        if not isinstance(metrics, (builtins.list, tuple)):
            problems.append(f"metrics must be a list, got {type(metrics).__name__}")
            metrics = ()
        for i, m in enumerate(metrics):
            if not isinstance(m, Mapping):
                problems.append(f"metrics[{i}] must be a mapping, got {m!r}")
                continue
            miss = [f"metrics[{i}].{k}" for k in _METRIC_REQUIRED if m.get(k) is None]
            missing += miss
            extra = sorted(set(m) - set(_METRIC_REQUIRED))
            if extra:
                problems.append(f"unknown metrics[{i}] field(s) {extra}")
            v, seeds = m.get("value"), m.get("seeds")
            ok = not miss
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                problems.append(f"metrics[{i}].value must be a finite number, got {v!r}")
                ok = False
            if seeds is not None and (not isinstance(seeds, (builtins.list, tuple)) or not seeds
                                      or not all(_is_int(s) for s in seeds)):
                problems.append(f"metrics[{i}].seeds must be a non-empty list of integers, got {seeds!r}")
                ok = False
            for k in ("name", "evaluator", "protocol", "split"):
                text(m.get(k), f"metrics[{i}].{k}")
            if ok:
                parsed_metrics.append(Metric(str(m["name"]), float(v), str(m["evaluator"]), str(m["protocol"]),
                                             tuple(int(s) for s in seeds), str(m["split"])))
        names = [(m.name, m.split) for m in parsed_metrics]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            problems.append(f"metrics repeated (name, split): {dup}")

    if missing:
        problems.insert(0, f"missing field(s) {missing}")
    if problems:
        raise CardError(f"zoo card {source}: " + "; ".join(problems))
    return Card(
        name=name, description=raw["description"], arch=arch, tag=tag,
        config=ModelConfig(tuple(config["overrides"]), _freeze(config["resolved"])),
        weights=Weights(file=weights["file"], sha256=weights["sha256"], size=int(weights["size"]),
                        format=weights["format"], url=weights.get("url"), hub_id=weights.get("hub_id")),
        data=_freeze(data), code_version=raw["code_version"], metrics=tuple(parsed_metrics),
        license=raw["license"], paper=raw.get("paper"), notes=raw.get("notes"), card_version=int(version),
        path=path,
    )


class _CardDumper(yaml.SafeDumper):
    """Block style, except short lists of scalars (``channels: [32, 64, 128, 128]``, ``seeds: [42]``)."""


def _represent_list(dumper: yaml.SafeDumper, data: builtins.list) -> yaml.Node:
    flow = len(data) <= 16 and all(isinstance(v, (int, float, str, bool)) or v is None for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_CardDumper.add_representer(builtins.list, _represent_list)


def _dump_card(data: Mapping[str, Any]) -> str:
    return yaml.dump(data, Dumper=_CardDumper, sort_keys=False, allow_unicode=True, width=120)



# ---------------------------------------------------------------------------------------------------- registry
def zoo_root(path: str | os.PathLike | None = None) -> Path:
    """The zoo directory: ``path`` if given, else ``$GALA_ZOO``, else ``zoo/`` at the repository root."""
    if path is not None:
        return Path(path)
    env = os.environ.get("GALA_ZOO")
    return Path(env) if env else _REPO_ROOT / "zoo"


def list(*, zoo_dir: str | os.PathLike | None = None) -> builtins.list[str]:  # noqa: A001 (the zoo's verb)
    """Sorted names of the cards in the zoo directory (``<name>.yaml``; a missing directory is an empty zoo)."""
    root = zoo_root(zoo_dir)
    if not root.is_dir():
        return []
    return sorted(p.name[: -len(".yaml")] for p in root.glob("*.yaml") if p.is_file())


def card(name: str, *, zoo_dir: str | os.PathLike | None = None) -> Card:
    """The validated card of ``name``. Unknown names raise :class:`UnknownEntryError` (a KeyError) naming the
    closest entries; a malformed card raises :class:`CardError` naming every bad or missing field."""
    root = zoo_root(zoo_dir)
    path = root / f"{name}.yaml"
    # A name is a file stem in the zoo directory, never a path that could reach outside it.
    if not isinstance(name, str) or "/" in name or "\\" in name or not path.is_file():
        known = list(zoo_dir=root)
        close = difflib.get_close_matches(str(name), known, n=3, cutoff=0.5)
        hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        raise UnknownEntryError(f"no zoo entry {name!r} in {root}{hint} (entries: {known or 'none'}; "
                                "`python -m gala_exp.zoo list`)")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CardError(f"zoo card {path} is not valid YAML: {exc}") from exc
    return Card.from_dict(raw, source=str(path), stem=name, path=path)


def weights_path(name: str, *, zoo_dir: str | os.PathLike | None = None) -> Path:
    """The local weights file of ``name``. Never downloads: a file that is not here raises
    :class:`WeightsNotFoundError` saying where to put it (and, for url/hub entries, where it can be fetched)."""
    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    path = root / c.weights.file
    if path.is_file():
        return path
    remote = [x for x in (c.weights.url, c.weights.hub_id and f"the Hugging Face Hub repo {c.weights.hub_id}") if x]
    if remote:
        raise WeightsNotFoundError(
            f"weights of zoo entry {name!r} are not on this machine. gala_exp.zoo uses no network access and never "
            f"downloads: fetch them yourself from {' or '.join(remote)} and put the file at {path} "
            f"(it must have sha256 {c.weights.sha256}, {c.weights.size} bytes)")
    raise WeightsNotFoundError(
        f"weights of zoo entry {name!r} are missing: expected {path} (sha256 {c.weights.sha256}). Rebuild the entry "
        f"with `python run.py {' '.join(c.config.overrides)}` (zoo/README.md)")


def _file_sha256(path: Path, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _check_size(path: Path, expected: int, actual: int) -> None:
    if actual != expected:
        raise IntegrityError(f"weights file {path} has {actual} bytes but its card says {expected}: it is not the "
                             "published file (truncated, replaced or edited); nothing was loaded")


def _check_hash(path: Path, expected: str, actual: str) -> None:
    if actual != expected:
        raise IntegrityError(f"weights file {path} fails its hash check: expected sha256 {expected}, actual "
                             f"{actual}; nothing was loaded")


def verify(name: str, *, zoo_dir: str | os.PathLike | None = None) -> Path:
    """Check ``name``'s weights against its card (size, then sha256); return the file's path.

    Raises :class:`WeightsNotFoundError` or :class:`IntegrityError` (naming the file, expected and actual values).
    """
    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    path = weights_path(name, zoo_dir=root)
    _check_size(path, c.weights.size, path.stat().st_size)  # cheap, and spares hashing a wrong multi-GB file
    _check_hash(path, c.weights.sha256, _file_sha256(path))
    return path


# ---------------------------------------------------------------------------------------------------- loading
def _instantiate(resolved: Mapping[str, Any], *, what: str) -> torch.nn.Module:
    import hydra
    import torch
    from omegaconf import OmegaConf

    model = hydra.utils.instantiate(OmegaConf.create(_thaw(resolved)))
    if not isinstance(model, torch.nn.Module):
        raise CardError(f"{what}: the resolved config builds a {type(model).__name__}, not a torch.nn.Module")
    return model


def build(c: Card) -> torch.nn.Module:
    """A freshly initialised model from the card's resolved config (``hydra.utils.instantiate``, as training does)."""
    return _instantiate(c.config.resolved, what=f"zoo entry {c.name!r}")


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


def _read_weights(path: Path, w: Weights, *, verify_hash: bool) -> dict[str, torch.Tensor]:
    """Bytes of ``path`` -> tensors, hashing the very bytes that are parsed (no check-then-reopen race)."""
    from safetensors import SafetensorError
    from safetensors.torch import load as load_bytes

    if verify_hash:
        _check_size(path, w.size, path.stat().st_size)
    data = path.read_bytes()
    if verify_hash:
        _check_size(path, w.size, len(data))
        _check_hash(path, w.sha256, hashlib.sha256(data).hexdigest())
    try:
        return load_bytes(data)
    except SafetensorError as exc:
        raise IntegrityError(f"weights file {path} is not a readable safetensors file: {exc}") from exc


def load(name: str, *, device: str | torch.device = "cpu", verify: bool = True,
         zoo_dir: str | os.PathLike | None = None) -> torch.nn.Module:
    """The model of zoo entry ``name``, weights loaded strictly, on ``device``, in eval mode.

    Order (module docstring): card -> local weights file -> size + sha256 (``verify=True``) -> parse -> build from
    ``config.resolved`` -> keys and shapes -> ``load_state_dict(strict=True)``. Buffers (codebooks, normaliser
    statistics) come from the weights like parameters do. Parameters keep ``requires_grad``; freeze them yourself
    for a frozen encoder.
    """
    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    path = weights_path(name, zoo_dir=root)
    state = _read_weights(path, c.weights, verify_hash=verify)
    model = build(c)
    load_state_dict_strict(model, state, source=f"weights {path} (zoo entry {name!r})")
    return model.to(device).eval()


# ---------------------------------------------------------------------------------------------------- publishing
def _state_for_saving(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    """CPU, contiguous, detached tensors; tensors sharing storage are copied apart (safetensors refuses aliases,
    and ``load_state_dict`` fills tied parameters from either copy)."""
    out, seen = {}, set()
    for k, v in model.state_dict().items():
        t = v.detach().cpu().contiguous()
        ptr = t.untyped_storage().data_ptr() if t.numel() else None
        if ptr is not None and ptr in seen:
            t = t.clone()
        elif ptr is not None:
            seen.add(ptr)
        out[k] = t
    if not out:
        raise ValueError("publish: the model has an empty state dict; nothing to publish")
    return out


def _plain_config(node: Any) -> dict[str, Any]:
    from omegaconf import DictConfig, OmegaConf

    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    if not isinstance(node, Mapping):
        raise TypeError(f"publish: resolved_config must be a mapping / DictConfig, got {type(node).__name__}")
    return _thaw(_freeze(node))  # deep copy as plain dicts and lists


def _as_metric(m: Metric | Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(m, Metric):
        return {"name": m.name, "value": m.value, "evaluator": m.evaluator, "protocol": m.protocol,
                "seeds": builtins.list(m.seeds), "split": m.split}
    d = dict(m)
    if "value" in d and hasattr(d["value"], "item"):
        d["value"] = d["value"].item()
    if isinstance(d.get("value"), int) and not isinstance(d["value"], bool):
        d["value"] = float(d["value"])
    if isinstance(d.get("seeds"), tuple):
        d["seeds"] = builtins.list(d["seeds"])
    return d


def _atomic_tmp(path: Path) -> Path:
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def publish(model: torch.nn.Module, *, name: str, description: str, overrides: Iterable[str],
            resolved_config: Mapping[str, Any] | DictConfig, data: Mapping[str, Any],
            metrics: Iterable[Metric | Mapping[str, Any]], license: str = "Apache-2.0",  # noqa: A002
            zoo_dir: str | os.PathLike | None = None, paper: str | None = None, notes: str | None = None,
            url: str | None = None, hub_id: str | None = None, code_version: str | None = None) -> Card:
    """Write ``<zoo_dir>/<name>.safetensors`` and ``<zoo_dir>/<name>.yaml``; return the card.

    Args:
        model: the trained model; its whole state dict (parameters and buffers) is saved.
        name: ``<arch>.<tag>``.
        overrides: the Hydra overrides that rebuild the entry (``python run.py <overrides>``).
        resolved_config: the model node that built ``model``; interpolations are resolved here, and publishing
            stops if it does not build a model with ``model``'s keys and shapes (so every card loads).
        data: ``dataset`` (config name), ``seed``, ``steps`` (+ anything else worth recording).
        metrics: :class:`Metric` or mappings with its fields.
        code_version: defaults to the checkout's git sha (``-dirty`` with uncommitted changes to the code:
            :data:`CODE_PATHS`; the zoo folder itself and the docs do not count).

    Both files are written to temporary names and renamed into place, so a crash never leaves half a file.
    """
    from safetensors.torch import save_file

    root = zoo_root(zoo_dir)
    arch, _, tag = str(name).partition(".")
    if not (_ARCH.match(arch) and _TAG.match(tag)):
        raise CardError(f"publish: name {name!r} must be '<arch>.<tag>' (e.g. 'gala.mini'; arch {_ARCH.pattern}, "
                        f"tag {_TAG.pattern})")
    if code_version is None:
        from gala_exp.train import git_sha

        code_version = git_sha(_REPO_ROOT, paths=CODE_PATHS) or "unknown"
        if code_version.endswith("-dirty"):
            log.warning("publishing %s from a checkout with uncommitted changes (code_version %s)", name,
                        code_version)
    resolved = _plain_config(resolved_config)
    bad = _unresolved(resolved, "resolved_config")
    if bad:
        raise CardError(f"publish {name!r}: resolved_config still has interpolations at {bad[:5]}")
    state = _state_for_saving(model)
    # The card must build a model these weights fit, or it could never be loaded: check before writing anything.
    check_state_dict(_instantiate(resolved, what=f"publish {name!r}").state_dict(), state,
                     source=f"publish {name!r}: the state dict of `model`")
    weights = {"file": f"{name}.safetensors", "url": url, "hub_id": hub_id, "format": WEIGHTS_FORMAT}
    raw = {
        "card_version": CARD_VERSION, "name": name, "description": description, "arch": arch, "tag": tag,
        "config": {"overrides": [str(o) for o in overrides], "resolved": resolved},
        "weights": {k: v for k, v in weights.items() if v is not None},
        "data": dict(data), "code_version": code_version, "metrics": [_as_metric(m) for m in metrics],
        "license": license, "paper": paper, "notes": notes,
    }
    raw = {k: v for k, v in raw.items() if v is not None}

    root.mkdir(parents=True, exist_ok=True)
    weights_file, card_file = root / f"{name}.safetensors", root / f"{name}.yaml"
    tmp_weights, tmp_card = _atomic_tmp(weights_file), _atomic_tmp(card_file)
    try:
        save_file(state, str(tmp_weights), metadata={"zoo_name": name, "arch": arch, "code_version": code_version,
                                                     "format": "pt"})
        os.chmod(tmp_weights, 0o644)  # safetensors writes owner-only; a published file is for everyone to read
        raw["weights"].update(sha256=_file_sha256(tmp_weights), size=tmp_weights.stat().st_size)
        c = Card.from_dict(raw, source=f"{name} (publish)", stem=name, path=card_file)  # every field checked
        rebuild = " ".join(c.config.overrides) or "<overrides>"
        header = (f"# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with\n"
                  f"#   python run.py {rebuild}\n")
        tmp_card.write_text(header + _dump_card(c.to_dict()))
        os.replace(tmp_weights, weights_file)
        os.replace(tmp_card, card_file)
    finally:
        for tmp in (tmp_weights, tmp_card):
            tmp.unlink(missing_ok=True)
    log.info("published %s: %s (%d bytes, sha256 %s)", name, weights_file, c.weights.size, c.weights.sha256)
    return c


def _hydra_choices_and_overrides() -> tuple[dict[str, Any], builtins.list[str]]:
    """(config group choices, command-line overrides) of the running Hydra job; empty outside one (tests)."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hc = HydraConfig.get()
    except ValueError:
        return {}, []
    return dict(hc.runtime.choices), builtins.list(hc.overrides.task)


def publish_task(cfg: DictConfig) -> tuple[dict[str, Any], str]:
    """The ``publish`` task (``python run.py experiment=zoo_publish model=<arch>``): train, evaluate, publish.

    1. ``gala_exp.train.fit(cfg)`` trains stage 1 on ``cfg.data`` and returns its checkpoint;
    2. the model is rebuilt from ``cfg.model`` and the checkpoint's weights loaded strictly;
    3. ``cfg.evaluator`` (the recon evaluator) measures it (``gala_exp.eval.evaluate.run_evaluator``);
    4. :func:`publish` writes ``<publish.zoo_dir>/<arch>.<tag>.{safetensors,yaml}`` with those metrics.

    ``publish.arch`` defaults to the ``model`` group choice; the card's overrides are this job's command line
    without ``paths.*``, ``hydra.*`` and ``publish.zoo_dir`` (where files go does not change the entry).
    Returns (metrics, checkpoint path).
    """
    import hydra
    import torch
    from omegaconf import OmegaConf

    from gala_exp.eval.evaluate import ModelSource, card_metrics, run_evaluator
    from gala_exp.train import fit

    pc = cfg.publish
    choices, overrides = _hydra_choices_and_overrides()
    arch = pc.get("arch") or choices.get("model")
    if not arch:
        raise ValueError("publish.arch is not set and no Hydra `model` choice is known: pass publish.arch=<arch>")
    name = f"{arch}.{pc.tag}"
    dataset = pc.get("dataset") or choices.get("data")
    if not dataset:
        raise ValueError("publish.dataset is not set and no Hydra `data` choice is known: pass publish.dataset=<name>")
    overrides = [o for o in overrides
                 if not o.lstrip("+~").startswith(("paths.", "hydra.", "hydra/", "publish.zoo_dir="))]
    if not overrides:
        overrides = builtins.list(pc.get("overrides") or ["experiment=zoo_publish", f"model={arch}"])

    fit_metrics, ckpt = fit(cfg)
    if not ckpt:
        raise ValueError("zoo_publish: fit saved no checkpoint to publish; keep callbacks.model_checkpoint on")
    model = hydra.utils.instantiate(cfg.model)
    state = torch.load(ckpt, map_location="cpu", weights_only=False)  # this run's own Lightning checkpoint
    load_state_dict_strict(model, state["state_dict"], source=f"checkpoint {ckpt}")
    model.eval()

    evaluator = hydra.utils.instantiate(cfg.evaluator)
    results = run_evaluator(evaluator, model, cfg, ModelSource(ckpt_path=str(ckpt)))
    data_overrides = [o for o in overrides if o.startswith(("data=", "data.", "+data."))]
    c = publish(
        model, name=name, description=str(pc.description).format(arch=arch, tag=pc.tag), overrides=overrides,
        resolved_config=OmegaConf.to_container(cfg.model, resolve=True),
        data={"dataset": str(dataset), "seed": int(cfg.seed), "steps": int(fit_metrics.get("global_step", 0)),
              "overrides": data_overrides},
        metrics=card_metrics(results, evaluator, seeds=[int(cfg.seed)]),
        license=str(pc.license), zoo_dir=pc.get("zoo_dir"), paper=pc.get("paper"), notes=pc.get("notes"),
        url=pc.get("url"), hub_id=pc.get("hub_id"),
    )
    print(f"published {c.name}: {zoo_root(pc.get('zoo_dir')) / c.weights.file} ({c.weights.size} bytes, sha256 "
          f"{c.weights.sha256})")
    return {**results, "global_step": int(fit_metrics.get("global_step", 0))}, str(ckpt)


# ---------------------------------------------------------------------------------------------------- CLI
def _human_size(n: int) -> str:
    if n < 1024:
        return f"{n} B"
    size, unit = n / 1024, "KB"
    for bigger in ("MB", "GB"):
        if size < 1024:
            break
        size, unit = size / 1024, bigger
    return f"{size:.1f} {unit}"


def _key_metrics(c: Card, limit: int = 3) -> str:
    order = {k: i for i, k in enumerate(KEY_METRICS)}
    ms = sorted(c.metrics, key=lambda m: order.get(m.name, len(order)))[:limit]
    return ", ".join(f"{m.name}={m.value:.4g}" for m in ms) or "-"


def _table(rows: Sequence[Sequence[str]], header: Sequence[str]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*header), fmt.format(*("-" * w for w in widths)),
                      *(fmt.format(*map(str, r)) for r in rows)])


def _cli_list(root: Path) -> int:
    names = list(zoo_dir=root)
    if not names:
        print(f"no cards in {root} (publish one: python run.py experiment=zoo_publish model=<arch>)")
        return 0
    rows, status = [], 0
    for n in names:
        try:
            c = card(n, zoo_dir=root)
        except (CardError, OSError) as exc:
            rows.append([n, "?", "?", "?", f"invalid card: {exc}", "?"])
            status = 1
            continue
        rows.append([c.name, c.arch, f"{c.data['dataset']} ({c.data['steps']} steps, seed {c.data['seed']})",
                     _human_size(c.weights.size), _key_metrics(c), c.license])
    print(_table(rows, ["name", "arch", "data", "size", "key metrics", "license"]))
    return status


def _cli_verify(root: Path, names: Sequence[str]) -> int:
    names = builtins.list(names) or list(zoo_dir=root)
    if not names:
        print(f"no cards in {root}")
        return 0
    failed = 0
    for n in names:
        try:
            path = verify(n, zoo_dir=root)
            print(f"ok      {n}  {path.name}  sha256 {card(n, zoo_dir=root).weights.sha256}")
        except (KeyError, CardError, IntegrityError, OSError) as exc:
            failed += 1
            print(f"FAILED  {n}  {exc}")
    print(f"{len(names) - failed} of {len(names)} verified")
    return 1 if failed else 0


def _cli_show(root: Path, name: str) -> int:
    c = card(name, zoo_dir=root)
    print(_dump_card(c.to_dict()).rstrip())
    try:
        path = verify(name, zoo_dir=root)
        print(f"# weights: {path} (verified)")
        return 0
    except (IntegrityError, OSError) as exc:
        print(f"# weights: {exc}")
        return 1


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gala_exp.zoo {list,verify,show}`` (module docstring). Returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m gala_exp.zoo", description="gala-exp model zoo")
    parser.add_argument("--zoo-dir", default=None, help="zoo directory (default: $GALA_ZOO, else <repo>/zoo)")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="table of the entries")
    p = sub.add_parser("verify", help="check weights hashes (all entries, or the named ones)")
    p.add_argument("names", nargs="*")
    p = sub.add_parser("show", help="one card, and whether its weights verify")
    p.add_argument("name")
    args = parser.parse_args(argv)
    root = zoo_root(args.zoo_dir)
    try:
        if args.command == "list":
            return _cli_list(root)
        if args.command == "verify":
            return _cli_verify(root, args.names)
        return _cli_show(root, args.name)
    except (UnknownEntryError, CardError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
