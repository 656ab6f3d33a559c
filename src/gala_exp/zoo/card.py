"""A zoo card: the schema of ``zoo/<arch>.<tag>.yaml``, its validation, and how it is written.

A card is timm's ``PretrainedCfg`` plus LeRobot's self-describing checkpoint: what built the entry (the Hydra
overrides and the resolved model config), the data and its contract (``data.contract``: the corpus and every data
setting the model's inputs depend on), the weights file and its hash, the fingerprint file (stored inputs and
outputs, ``gala_exp.zoo.fingerprint``) and its hash, the metrics with the evaluator and protocol that measured
them, and the license. :meth:`Card.from_dict` checks every field and names each bad or
missing one in a single :class:`CardError`; :func:`dump_card` writes the YAML ``publish`` stores. Plain data only:
this module imports neither torch nor any other part of the package.
"""

from __future__ import annotations

import builtins
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import yaml

__all__ = ["ARCH", "CARD_VERSION", "CONTRACT_KEYS", "TAG", "WEIGHTS_FORMAT", "Card", "CardError", "Fingerprint",
           "Metric", "ModelConfig", "Weights", "dump_card", "freeze", "read_card", "thaw", "unresolved"]

#: Card schema version written by ``publish``; a card from a newer schema is refused, not half-read.
#: 1: the first schema. 2: + ``fingerprint`` and ``data.contract`` (both optional: a version-1 card still reads).
CARD_VERSION = 2
#: ``data.contract``: what the model's inputs depend on (``gala_exp.tasks.publish.data_contract`` reads them from
#: the resolved data config). ``corpus_*`` are the generated mini corpus's (None for real datasets).
CONTRACT_KEYS = ("corpus", "corpus_version", "corpus_seed", "corpus_scale", "sources", "embodiments", "image_size",
                 "num_views", "num_points", "num_keypoints", "native_dim", "point_scale", "pair_frame",
                 "axis_convention", "goal_offset_s", "frames")
WEIGHTS_FORMAT = "safetensors"

#: ``<arch>.<tag>``: the architecture (a ``conf/model`` option), then the recipe and data that made the weights.
ARCH = re.compile(r"^[a-z][a-z0-9_]*$")
TAG = re.compile(r"^[a-z0-9][a-z0-9_\-]*(\.[a-z0-9][a-z0-9_\-]*)*$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")


class CardError(ValueError):
    """A card that is malformed: missing or ill-typed fields, unresolved config, a newer schema."""

def freeze(value: Any) -> Any:
    """Plain YAML data -> read-only views (mappings) and tuples (sequences), recursively."""
    if isinstance(value, Mapping):
        return MappingProxyType({str(k): freeze(v) for k, v in value.items()})
    if isinstance(value, (builtins.list, tuple)):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """Inverse of :func:`freeze`: plain dicts and lists again (for YAML and hydra.utils.instantiate)."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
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
class Fingerprint:
    """The stored inputs and outputs (``gala_exp.zoo.fingerprint``): the file (relative to the zoo directory), its
    hash and size, the tolerances its float outputs are compared with, how many samples it holds, and the code that
    wrote it (it can be rewritten later than the weights: ``python -m gala_exp.tasks.publish fingerprint
    NAME``)."""

    file: str
    sha256: str
    size: int
    rtol: float
    atol: float
    samples: int
    code_version: str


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
    fingerprint: Fingerprint | None = None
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
            "config": {"overrides": builtins.list(self.config.overrides), "resolved": thaw(self.config.resolved)},
            "weights": {k: v for k, v in (("file", self.weights.file), ("url", self.weights.url),
                                          ("hub_id", self.weights.hub_id), ("sha256", self.weights.sha256),
                                          ("size", self.weights.size), ("format", self.weights.format))
                        if v is not None},
        }
        if self.fingerprint is not None:
            f = self.fingerprint
            out["fingerprint"] = {"file": f.file, "sha256": f.sha256, "size": f.size, "rtol": f.rtol, "atol": f.atol,
                                  "samples": f.samples, "code_version": f.code_version}
        out.update({
            "data": thaw(self.data),
            "code_version": self.code_version,
            "metrics": [{"name": m.name, "value": m.value, "evaluator": m.evaluator, "protocol": m.protocol,
                         "seeds": builtins.list(m.seeds), "split": m.split} for m in self.metrics],
            "license": self.license,
        })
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
_OPTIONAL = ("paper", "notes", "card_version", "fingerprint")
_WEIGHTS_REQUIRED = ("file", "sha256", "size", "format")
_WEIGHTS_OPTIONAL = ("url", "hub_id")
_DATA_REQUIRED = ("dataset", "seed", "steps")
_FINGERPRINT_FIELDS = ("file", "sha256", "size", "rtol", "atol", "samples", "code_version")
_METRIC_REQUIRED = ("name", "value", "evaluator", "protocol", "seeds", "split")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def unresolved(value: Any, where: str) -> builtins.list[str]:
    """Paths inside ``value`` that still hold an interpolation (``${...}``)."""
    if isinstance(value, Mapping):
        return [p for k, v in value.items() for p in unresolved(v, f"{where}.{k}")]
    if isinstance(value, (builtins.list, tuple)):
        return [p for i, v in enumerate(value) for p in unresolved(v, f"{where}[{i}]")]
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
    if isinstance(arch, str) and not ARCH.match(arch):
        problems.append(f"arch {arch!r} must match {ARCH.pattern}")
    if isinstance(tag, str) and not TAG.match(tag):
        problems.append(f"tag {tag!r} must match {TAG.pattern}")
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
                bad = unresolved(res, "config.resolved")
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

    fp = raw.get("fingerprint")
    parsed_fp = None
    if fp is not None:
        if not _is_int(version) or version < 2:
            problems.append("fingerprint needs card_version >= 2")
        if not isinstance(fp, Mapping):
            problems.append(f"fingerprint must be a mapping, got {type(fp).__name__}")
        else:
            miss = [f"fingerprint.{k}" for k in _FINGERPRINT_FIELDS if fp.get(k) is None]
            missing += miss
            extra = sorted(set(fp) - set(_FINGERPRINT_FIELDS))
            if extra:
                problems.append(f"unknown fingerprint field(s) {extra}")
            f, sha, size = fp.get("file"), fp.get("sha256"), fp.get("size")
            ok = not miss
            if f is not None and (not isinstance(f, str) or Path(f).is_absolute() or ".." in Path(f).parts):
                problems.append(f"fingerprint.file {f!r} must be a path relative to the zoo directory, inside it")
                ok = False
            if sha is not None and (not isinstance(sha, str) or not _SHA256.match(sha)):
                problems.append(f"fingerprint.sha256 must be 64 lowercase hex digits, got {sha!r}")
                ok = False
            for k in ("size", "samples"):
                if fp.get(k) is not None and (not _is_int(fp[k]) or fp[k] <= 0):
                    problems.append(f"fingerprint.{k} must be a positive integer, got {fp[k]!r}")
                    ok = False
            for k in ("rtol", "atol"):
                v = fp.get(k)
                if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0
                                      or not math.isfinite(v)):
                    problems.append(f"fingerprint.{k} must be a finite number >= 0, got {v!r}")
                    ok = False
            text(fp.get("code_version"), "fingerprint.code_version")
            if ok:
                parsed_fp = Fingerprint(str(f), str(sha), int(size), float(fp["rtol"]), float(fp["atol"]),
                                        int(fp["samples"]), str(fp["code_version"]))

    data = raw.get("data")
    if data is not None:
        if not isinstance(data, Mapping):
            problems.append(f"data must be a mapping, got {type(data).__name__}")
        else:
            missing += [f"data.{k}" for k in _DATA_REQUIRED if data.get(k) is None]
            for k in ("seed", "steps"):
                if data.get(k) is not None and (not _is_int(data[k]) or data[k] < 0):
                    problems.append(f"data.{k} must be an integer >= 0, got {data[k]!r}")
            contract = data.get("contract")
            if contract is not None:
                if not _is_int(version) or version < 2:
                    problems.append("data.contract needs card_version >= 2")
                if not isinstance(contract, Mapping):
                    problems.append(f"data.contract must be a mapping, got {type(contract).__name__}")
                else:
                    absent = [k for k in CONTRACT_KEYS if k not in contract]
                    extra = sorted(set(contract) - set(CONTRACT_KEYS))
                    if absent:
                        problems.append(f"data.contract lacks {absent} (it records {list(CONTRACT_KEYS)})")
                    if extra:
                        problems.append(f"unknown data.contract field(s) {extra}")
                    bad = unresolved(contract, "data.contract")
                    if bad:
                        problems.append(f"data.contract must be fully resolved; interpolations left at {bad[:5]}")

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
        config=ModelConfig(tuple(config["overrides"]), freeze(config["resolved"])),
        weights=Weights(file=weights["file"], sha256=weights["sha256"], size=int(weights["size"]),
                        format=weights["format"], url=weights.get("url"), hub_id=weights.get("hub_id")),
        data=freeze(data), code_version=raw["code_version"], metrics=tuple(parsed_metrics),
        license=raw["license"], paper=raw.get("paper"), notes=raw.get("notes"), fingerprint=parsed_fp,
        card_version=int(version),
        path=path,
    )


class _CardDumper(yaml.SafeDumper):
    """Block style, except short lists of scalars (``channels: [32, 64, 128, 128]``, ``seeds: [42]``)."""


def _represent_list(dumper: yaml.SafeDumper, data: builtins.list) -> yaml.Node:
    flow = len(data) <= 16 and all(isinstance(v, (int, float, str, bool)) or v is None for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_CardDumper.add_representer(builtins.list, _represent_list)


def dump_card(data: Mapping[str, Any]) -> str:
    return yaml.dump(data, Dumper=_CardDumper, sort_keys=False, allow_unicode=True, width=120)


def read_card(path: Path, *, stem: str | None = None) -> Card:
    """The validated card in the YAML file ``path`` (``stem``: the name the file must carry)."""
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise CardError(f"zoo card {path} is not valid YAML: {exc}") from exc
    return Card.from_dict(raw, source=str(path), stem=stem, path=path)
