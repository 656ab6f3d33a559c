"""The zoo store: the cards in the zoo directory, their weights' integrity, strict loading, publishing.

::

    load("gala.mini")
      card ──► weights file, local only (never downloaded) ──► size, then sha256 of the bytes ──► safetensors
      card.config.resolved ──► gala_exp.models.factory.instantiate_model ──► keys and shapes checked
          ──► load_state_dict(strict) ──► eval

The registry is explicit: the cards in the zoo directory, nothing discovered elsewhere; an unknown name fails with
the closest known names. Every check happens before anything is built or loaded: a wrong size or hash fails before
the weights are parsed, and a state dict whose keys or shapes do not fit the model fails before any tensor is
copied, so a caller never holds a half-loaded model.

The fingerprint (``<name>.fingerprint.safetensors``: stored inputs and the model's outputs on them,
:mod:`gala_exp.zoo.fingerprint`) is hash-checked by :func:`verify` like the weights and re-measured by
:func:`check_fingerprint`; :func:`write_fingerprint` (re)writes it for an existing entry without retraining.

The zoo directory is ``$GALA_ZOO`` if set, else ``zoo/`` at the repository root. This module imports no task and
no evaluator: the publish task (train, evaluate, then :func:`publish`) is ``gala_exp.tasks.publish``.
"""

from __future__ import annotations

import builtins
import difflib
import hashlib
import logging
import os
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gala_exp.moved import new_target as moved_target
from gala_exp.models.factory import NotAModuleError, check_state_dict, instantiate_model, load_state_dict_strict
from gala_exp.zoo.card import (
    ARCH,
    CARD_VERSION,
    TAG,
    WEIGHTS_FORMAT,
    Card,
    CardError,
    Metric,
    Weights,
    dump_card,
    freeze,
    read_card,
    thaw,
    unresolved,
)

if TYPE_CHECKING:  # torch, hydra and safetensors load lazily: `python -m gala_exp.zoo list` stays fast
    import torch
    from omegaconf import DictConfig

log = logging.getLogger(__name__)

__all__ = ["CODE_PATHS", "FINGERPRINT_SUFFIX", "IntegrityError", "UnknownEntryError", "WeightsNotFoundError", "build",
           "card", "check_fingerprint", "file_sha256", "fingerprint_path", "list", "load", "publish", "verify",
           "weights_path", "write_fingerprint", "zoo_root"]

_REPO_ROOT = Path(__file__).resolve().parents[3]  # src/gala_exp/zoo/store.py -> the checkout (editable install)
#: What a card's code_version vouches for: uncommitted changes here make it ``<sha>-dirty``.
CODE_PATHS: tuple[str, ...] = ("src", "conf", "run.py", "pyproject.toml")
#: ``<name>`` + this = the fingerprint file beside the card.
FINGERPRINT_SUFFIX = ".fingerprint.safetensors"


# ---------------------------------------------------------------------------------------------------- errors
class UnknownEntryError(KeyError):
    """A name that is not in the zoo; the message lists the closest names."""

    def __str__(self) -> str:  # KeyError would print the repr of the whole message
        return str(self.args[0]) if self.args else ""


class IntegrityError(ValueError):
    """The weights file is not the one the card describes (size or sha256)."""


class WeightsNotFoundError(FileNotFoundError):
    """The card's weights are not on this machine (the zoo never downloads them)."""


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
    return read_card(path, stem=name)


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


def file_sha256(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    """The sha256 hex digest of a file's bytes, read in chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def _check_size(path: Path, expected: int, actual: int, what: str = "weights") -> None:
    if actual != expected:
        raise IntegrityError(f"{what} file {path} has {actual} bytes but its card says {expected}: it is not the "
                             "published file (truncated, replaced or edited); nothing was loaded")


def _check_hash(path: Path, expected: str, actual: str, what: str = "weights") -> None:
    if actual != expected:
        raise IntegrityError(f"{what} file {path} fails its hash check: expected sha256 {expected}, actual "
                             f"{actual}; nothing was loaded")


def fingerprint_path(name: str, *, zoo_dir: str | os.PathLike | None = None) -> Path | None:
    """The fingerprint file of ``name`` (None when its card records none); a recorded but absent file is a
    :class:`WeightsNotFoundError` naming the command that rewrites it."""
    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    if c.fingerprint is None:
        return None
    path = root / c.fingerprint.file
    if not path.is_file():
        raise WeightsNotFoundError(f"fingerprint of zoo entry {name!r} is missing: expected {path} (sha256 "
                                   f"{c.fingerprint.sha256}); rewrite it with `python -m gala_exp.tasks.publish "
                                   f"fingerprint {name}`")
    return path


def verify(name: str, *, zoo_dir: str | os.PathLike | None = None) -> Path:
    """Check ``name``'s weights, and its fingerprint file if the card records one, against the card (size, then
    sha256); return the weights file's path.

    Raises :class:`WeightsNotFoundError` or :class:`IntegrityError` (naming the file, expected and actual values).
    """
    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    path = weights_path(name, zoo_dir=root)
    _check_size(path, c.weights.size, path.stat().st_size)  # cheap, and spares hashing a wrong multi-GB file
    _check_hash(path, c.weights.sha256, file_sha256(path))
    fp = fingerprint_path(name, zoo_dir=root)
    if fp is not None:
        _check_size(fp, c.fingerprint.size, fp.stat().st_size, "fingerprint")
        _check_hash(fp, c.fingerprint.sha256, file_sha256(fp), "fingerprint")
    return path


# ---------------------------------------------------------------------------------------------------- loading
def _instantiate(resolved: Mapping[str, Any], *, what: str) -> torch.nn.Module:
    try:
        return instantiate_model(resolved, what=what)
    except NotAModuleError as exc:  # a card (or a publish call) whose config is not a model's
        raise CardError(str(exc)) from exc


def moved_targets(node: Any, *, what: str) -> Any:
    """``node`` with every ``_target_`` whose module moved (:data:`gala_exp.moved.MOVED_MODULES`) rewritten to
    its new path, each with a warning: a card written before a rename loads without being republished."""
    if isinstance(node, Mapping):
        out = {k: moved_targets(v, what=what) for k, v in node.items()}
        target = out.get("_target_")
        new = moved_target(target) if isinstance(target, str) else None
        if new is not None:
            warnings.warn(f"{what}: _target_ {target} moved to {new} (read through gala_exp.moved)", FutureWarning,
                          stacklevel=2)
            out["_target_"] = new
        return out
    if isinstance(node, (builtins.list, tuple)):  # `list` is this module's zoo listing
        return type(node)(moved_targets(v, what=what) for v in node)
    return node


def build(c: Card) -> torch.nn.Module:
    """A freshly initialised model from the card's resolved config (``instantiate_model``, as training does); a
    ``_target_`` whose module moved since the card was written is read at its new path (:func:`moved_targets`)."""
    what = f"zoo entry {c.name!r}"
    return _instantiate(moved_targets(c.config.resolved, what=what), what=what)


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
    return thaw(freeze(node))  # deep copy as plain dicts and lists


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
            url: str | None = None, hub_id: str | None = None, code_version: str | None = None,
            fingerprint: tuple[Mapping[str, torch.Tensor], Mapping[str, str]] | None = None) -> Card:
    """Write ``<zoo_dir>/<name>.safetensors`` and ``<zoo_dir>/<name>.yaml`` (and ``<name>.fingerprint.safetensors``
    with ``fingerprint``); return the card.

    Args:
        model: the trained model; its whole state dict (parameters and buffers) is saved.
        name: ``<arch>.<tag>``.
        overrides: the Hydra overrides that rebuild the entry (``python run.py <overrides>``).
        resolved_config: the model node that built ``model``; interpolations are resolved here, and publishing
            stops if it does not build a model with ``model``'s keys and shapes (so every card loads).
        data: ``dataset`` (config name), ``seed``, ``steps``, ``contract`` (``gala_exp.zoo.contract``; + anything
            else worth recording).
        metrics: :class:`Metric` or mappings with its fields.
        code_version: defaults to the checkout's git sha (``-dirty`` with uncommitted changes to the code:
            :data:`CODE_PATHS`; the zoo folder itself and the docs do not count).
        fingerprint: (tensors, metadata) of :func:`gala_exp.zoo.fingerprint.make` for ``model``.

    All files are written to temporary names and renamed into place, so a crash never leaves half a file.
    """
    from safetensors.torch import save_file

    root = zoo_root(zoo_dir)
    arch, _, tag = str(name).partition(".")
    if not (ARCH.match(arch) and TAG.match(tag)):
        raise CardError(f"publish: name {name!r} must be '<arch>.<tag>' (e.g. 'gala.mini'; arch {ARCH.pattern}, "
                        f"tag {TAG.pattern})")
    if code_version is None:
        from gala_exp.provenance import git_sha

        code_version = git_sha(_REPO_ROOT, paths=CODE_PATHS) or "unknown"
        if code_version.endswith("-dirty"):
            log.warning("publishing %s from a checkout with uncommitted changes (code_version %s)", name,
                        code_version)
    resolved = _plain_config(resolved_config)
    bad = unresolved(resolved, "resolved_config")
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
    fp_file = root / f"{name}{FINGERPRINT_SUFFIX}"
    tmp_weights, tmp_card, tmp_fp = _atomic_tmp(weights_file), _atomic_tmp(card_file), _atomic_tmp(fp_file)
    try:
        save_file(state, str(tmp_weights), metadata={"zoo_name": name, "arch": arch, "code_version": code_version,
                                                     "format": "pt"})
        os.chmod(tmp_weights, 0o644)  # safetensors writes owner-only; a published file is for everyone to read
        raw["weights"].update(sha256=file_sha256(tmp_weights), size=tmp_weights.stat().st_size)
        if fingerprint is not None:
            raw["fingerprint"] = _save_fingerprint(tmp_fp, fp_file.name, name, fingerprint, code_version)
        c = Card.from_dict(raw, source=f"{name} (publish)", stem=name, path=card_file)  # every field checked
        tmp_card.write_text(_card_text(c))
        os.replace(tmp_weights, weights_file)
        if fingerprint is not None:
            os.replace(tmp_fp, fp_file)
        os.replace(tmp_card, card_file)
    finally:
        for tmp in (tmp_weights, tmp_card, tmp_fp):
            tmp.unlink(missing_ok=True)
    log.info("published %s: %s (%d bytes, sha256 %s)", name, weights_file, c.weights.size, c.weights.sha256)
    return c


def _card_text(c: Card) -> str:
    rebuild = " ".join(c.config.overrides) or "<overrides>"
    header = (f"# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with\n"
              f"#   python run.py {rebuild}\n")
    return header + dump_card(c.to_dict())


def _save_fingerprint(tmp: Path, file: str, name: str, fingerprint: tuple[Mapping[str, torch.Tensor],
                      Mapping[str, str]], code_version: str) -> dict[str, Any]:
    """Write the fingerprint to ``tmp``; -> the card's ``fingerprint`` block (``file`` = its final name)."""
    from gala_exp.zoo import fingerprint as fpmod

    tensors, meta = fingerprint
    fpmod.save_file(tensors, tmp, {**meta, "zoo_name": name, "code_version": code_version})
    os.chmod(tmp, 0o644)
    return {"file": file, "sha256": file_sha256(tmp), "size": tmp.stat().st_size, "rtol": float(meta["rtol"]),
            "atol": float(meta["atol"]), "samples": int(meta["samples"]), "code_version": code_version}


# ---------------------------------------------------------------------------------------------------- fingerprints
def write_fingerprint(name: str, fingerprint: tuple[Mapping[str, torch.Tensor], Mapping[str, str]], *,
                      data_contract: Mapping[str, Any] | None = None, code_version: str | None = None,
                      zoo_dir: str | os.PathLike | None = None) -> Card:
    """(Re)write the fingerprint of an existing entry, without retraining: ``<name>.fingerprint.safetensors`` and
    the card's ``fingerprint`` block (+ ``data.contract`` when given; the card becomes :data:`CARD_VERSION`). The
    weights are verified first and never written. ``gala_exp.tasks.publish.write_fingerprint`` makes
    ``fingerprint`` from the card's data config (``python -m gala_exp.tasks.publish fingerprint NAME``)."""
    root = zoo_root(zoo_dir)
    existing = card(name, zoo_dir=root)
    path = weights_path(name, zoo_dir=root)
    _check_size(path, existing.weights.size, path.stat().st_size)
    _check_hash(path, existing.weights.sha256, file_sha256(path))
    if code_version is None:
        from gala_exp.provenance import git_sha

        code_version = git_sha(_REPO_ROOT, paths=CODE_PATHS) or "unknown"
    raw = existing.to_dict()
    raw["card_version"] = CARD_VERSION
    if data_contract is not None:
        raw["data"] = {**raw["data"], "contract": thaw(freeze(data_contract))}
    fp_file = root / f"{name}{FINGERPRINT_SUFFIX}"
    card_file = root / f"{name}.yaml"
    tmp_fp, tmp_card = _atomic_tmp(fp_file), _atomic_tmp(card_file)
    try:
        raw["fingerprint"] = _save_fingerprint(tmp_fp, fp_file.name, name, fingerprint, code_version)
        c = Card.from_dict(raw, source=f"{name} (fingerprint)", stem=name, path=card_file)
        tmp_card.write_text(_card_text(c))
        os.replace(tmp_fp, fp_file)
        os.replace(tmp_card, card_file)
    finally:
        for tmp in (tmp_fp, tmp_card):
            tmp.unlink(missing_ok=True)
    log.info("fingerprinted %s: %s (%d bytes, sha256 %s)", name, fp_file, c.fingerprint.size, c.fingerprint.sha256)
    return c


def check_fingerprint(name: str, *, model: torch.nn.Module | None = None,
                      zoo_dir: str | os.PathLike | None = None) -> dict[str, tuple[float, float]]:
    """Re-measure ``name``'s fingerprint: its stored inputs through ``model`` (default: ``load(name)``), compared
    with the stored outputs at the card's ``rtol`` / ``atol`` (code indices and masks exactly). Returns the largest
    (absolute, relative) deviation per float output; raises
    :class:`~gala_exp.zoo.fingerprint.FingerprintMismatchError` naming every output key that differs, a
    :class:`CardError` when the card records no fingerprint, :class:`IntegrityError` for a tampered file."""
    from gala_exp.zoo import fingerprint as fpmod

    root = zoo_root(zoo_dir)
    c = card(name, zoo_dir=root)
    if c.fingerprint is None:
        raise CardError(f"zoo entry {name!r} has no fingerprint; write one with `python -m gala_exp.tasks.publish "
                        f"fingerprint {name}`")
    path = fingerprint_path(name, zoo_dir=root)
    data = path.read_bytes()
    _check_size(path, c.fingerprint.size, len(data), "fingerprint")
    _check_hash(path, c.fingerprint.sha256, hashlib.sha256(data).hexdigest(), "fingerprint")
    inputs, stored, margins, _ = fpmod.load_file(data)
    if model is None:
        model = load(name, zoo_dir=root)
    measured, _ = fpmod.measure(model, inputs)
    bad = fpmod.compare(stored, measured, rtol=c.fingerprint.rtol, atol=c.fingerprint.atol, margins=margins)
    if bad:
        raise fpmod.FingerprintMismatchError(
            f"zoo entry {name!r}: outputs on the stored fingerprint inputs ({path.name}) differ from the stored ones "
            f"(rtol={c.fingerprint.rtol}, atol={c.fingerprint.atol}):\n  " + "\n  ".join(bad))
    return fpmod.deviations(stored, measured)
