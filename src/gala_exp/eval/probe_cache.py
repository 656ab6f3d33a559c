"""Frozen stage-1 embeddings for the motion probe: computed once per (model, data, split), cached on disk (App. B).

Here, not in ``models/probe``: this module reads datasets (the data module's splits) and reads and writes cache
files, and models read neither. What the probe network itself is stays in :mod:`gala_exp.models.probe.module`.

The stage-1 encoders are frozen, so the probe trains on stored post-quantisation latents instead of re-running
the encoders every epoch::

    GalaDataModule(stage="probe") split ──(every pair once, in order)──> make_geometry(train=False) on the device
        └─> LatentActionModule.encode(batch) ──> cache file  <cache_dir>/<split>-<model digest>-<data digest>.pt
              torch.save({"meta": {...}, "latents": {key: (N, ...)}, "ids": {dataset|episode|frame|task|embodiment:
                          (N,) int64}, "targets": {state, state_mask, motion_target, motion_mask, motion_dim_mask}})

    cache(s) ──assemble_streams(method)──> {stream name: (N, T_m, D_m)} ──> CachedEmbeddings ──> MotionProbeModule

Keys: the model digest hashes the model's class, geometry variant and every state-dict tensor (so it is the same
whether the weights came from a Lightning checkpoint or a zoo entry); the data digest hashes the resolved data
config minus loader-only settings (:data:`LOADER_ONLY_KEYS`). The dataset files themselves are not hashed: after
rewriting a dataset in place, delete the cache or set ``probe.cache.refresh=true``. Writes are atomic (temporary
file + rename), so concurrent sweep jobs computing the same cache never leave a torn file.

Training rows are drawn task- and episode-balanced (:class:`BalancedRowSampler`): row i has probability
``1 / (n_tasks * n_episodes(task_i) * n_rows(episode_i))`` — uniform over tasks, then over the task's episodes, then
over the episode's rows, the cached-row analogue of ``gala_exp.data.sampler.BalancedPairSampler``. *Reading*: a
task is a (dataset, task id) pair, an episode a (dataset, episode id) pair; sources are not weighted separately.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn
from torch.utils.data import DataLoader, Dataset, Sampler

from gala_exp.batch import SIDES as HAND_SLOTS
from gala_exp.models import methods
from gala_exp.models.probe.module import OPFA_STREAMS

log = logging.getLogger(__name__)

__all__ = [
    "CACHE_VERSION",
    "ID_KEYS",
    "MATCH_KEYS",
    "TARGET_KEYS",
    "BalancedRowSampler",
    "CachedEmbeddings",
    "assemble_streams",
    "cache_path",
    "compute_embeddings",
    "config_digest",
    "extract_split",
    "load_or_compute",
    "match_rows",
    "model_digest",
    "split_loader",
]

CACHE_VERSION = 1
ID_KEYS = ("dataset", "episode", "frame", "task", "embodiment")
#: A sample's identity for pairing two caches (OPFA with GALA w/o PC's visual latent): App. B's "sample identifier".
MATCH_KEYS = ("dataset", "episode", "frame")
TARGET_KEYS = ("state", "state_mask", "motion_target", "motion_mask", "motion_dim_mask")
#: Data-config keys that change how batches are loaded or drawn, never which samples a split holds or their values.
LOADER_ONLY_KEYS = ("batch_size", "num_workers", "pin_memory", "persistent_workers", "prefetch_factor",
                    "build_if_missing", "drop_last", "samples_per_epoch", "balance", "weighting", "augment")


# ---------------------------------------------------------------------------------------------------- digests
def model_digest(model: nn.Module) -> str:
    """sha256 (hex) of the model's class, geometry variant name and every state-dict tensor (name, dtype, shape,
    bytes, in sorted name order)."""
    h = hashlib.sha256()
    h.update(type(model).__qualname__.encode())
    h.update(str(getattr(getattr(model, "geometry", None), "name", "")).encode())
    for name, t in sorted(model.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def config_digest(node: Any, drop: Iterable[str] = LOADER_ONLY_KEYS) -> str:
    """sha256 (hex) of a (resolved) config mapping as canonical JSON, without the top-level keys ``drop``."""
    try:
        from omegaconf import OmegaConf

        if OmegaConf.is_config(node):
            node = OmegaConf.to_container(node, resolve=True)
    except ImportError:  # pragma: no cover - omegaconf is a dependency
        pass
    if not isinstance(node, Mapping):
        raise TypeError(f"config_digest: expected a mapping, got {type(node).__name__}")
    drop = set(drop)
    payload = {k: v for k, v in node.items() if k not in drop}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def cache_path(cache_dir: str | os.PathLike, split: str, model_hash: str, data_hash: str) -> Path:
    return Path(cache_dir) / f"{split}-{model_hash[:16]}-{data_hash[:16]}.pt"


# ---------------------------------------------------------------------------------------------------- extraction
def split_loader(datamodule, split: str) -> DataLoader:
    """Every pair of ``split`` exactly once, in global-id order (the training split too: no balanced draw here).

    Built from the datamodule's public pieces (``datasets``, ``eval_sampler``) with its batch size and workers.
    """
    from gala_exp.data.collate import collate

    if not getattr(datamodule, "datasets", None):
        datamodule.setup()
    if split not in datamodule.datasets:
        raise ValueError(f"the datamodule has no {split!r} split (splits: {list(datamodule.datasets)}); the probe "
                         "needs data stage 'probe'")
    workers = int(datamodule.num_workers)
    return DataLoader(datamodule.datasets[split], batch_size=datamodule.batch_size,
                      sampler=datamodule.eval_sampler(split), collate_fn=collate, num_workers=workers,
                      pin_memory=torch.cuda.is_available(), drop_last=False)


def _to_device(batch: Mapping[str, Any], device: torch.device) -> dict[str, Any]:
    return {k: (v.to(device, non_blocking=True) if isinstance(v, Tensor) else v) for k, v in batch.items()}


def _keep_latent(key: str, enc: Mapping[str, Tensor]) -> bool:
    """Post-quantisation embeddings and their masks; no code indices, and not the redundant (B, 2, Q, D) stack of
    the per-hand variants (``left`` / ``right`` carry it)."""
    if key.endswith("_indices"):
        return False
    if key in ("geometric", "geometric_mask") and "left" in enc:
        return False
    return True


@torch.no_grad()
def compute_embeddings(encoder: nn.Module, batches: Iterable[Mapping[str, Any]], *, device: str | torch.device,
                       prepare: Callable[[dict], dict] | None = None, dtype: torch.dtype = torch.float32,
                       ) -> dict[str, Any]:
    """Run ``encoder.encode`` over ``batches`` (collated CPU batches) and gather everything on the CPU.

    Args:
        encoder: a stage-1 model with ``encode(batch) -> {key: (B, ...)}`` (``LatentActionModule``); put in eval mode.
        batches: an iterable of collated batches (e.g. :func:`split_loader`).
        device: where the encoder runs (the batches are moved there).
        prepare: on-device batch preparation (``datamodule.make_geometry(batch, train=False)``: no augmentation).
        dtype: storage dtype of the float latents (float16 halves the cache for large probe sets).

    Returns ``{"latents": {key: (N, ...)}, "ids": {key: (N,) int64}, "targets": {key: (N, ...)}}``.
    """
    device = torch.device(device)
    encoder.eval().to(device)
    latents: dict[str, list[Tensor]] = {}
    ids: dict[str, list[Tensor]] = {k: [] for k in ID_KEYS}
    targets: dict[str, list[Tensor]] = {k: [] for k in TARGET_KEYS}
    for batch in batches:
        missing = [k for k in (*ID_KEYS, *TARGET_KEYS) if k not in batch]
        if missing:
            raise KeyError(f"probe batches need {missing} (docs/design.md §3 contract, data stage 'probe')")
        for k in ID_KEYS:
            ids[k].append(batch[k].to(torch.int64).cpu())
        for k in TARGET_KEYS:
            targets[k].append(batch[k].cpu())
        b = _to_device(batch, device)
        if prepare is not None:
            b = prepare(b)
        enc = encoder.encode(b)
        for k, v in enc.items():
            if _keep_latent(k, enc):
                v = v.detach().cpu()
                latents.setdefault(k, []).append(v.to(dtype) if v.is_floating_point() else v)
    if not ids["dataset"]:
        raise ValueError("compute_embeddings: no batches (is the split empty?)")
    return {"latents": {k: torch.cat(v) for k, v in latents.items()},
            "ids": {k: torch.cat(v) for k, v in ids.items()},
            "targets": {k: torch.cat(v) for k, v in targets.items()}}


def load_or_compute(path: str | os.PathLike, compute: Callable[[], dict], *, meta: Mapping[str, Any],
                    refresh: bool = False) -> dict[str, Any]:
    """The cache at ``path`` if it exists with the same ``meta``, else ``compute()`` saved there atomically.

    Concurrent callers (the seeds of one method in a parallel sweep) serialise on ``<path>.lock`` (``flock``), so
    one computes and the others then read its file; where the file system cannot lock, each computes (the
    atomic rename keeps that safe, only slower).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with _file_lock(path.with_name(path.name + ".lock")):
        if path.exists() and not refresh:
            cached = torch.load(path, map_location="cpu", weights_only=True)
            stored = cached.get("meta", {})
            if stored == {**meta, "version": CACHE_VERSION, "n": stored.get("n")}:
                log.info("probe embeddings: cache hit %s (%s rows)", path, stored.get("n"))
                return cached
            log.warning("probe embeddings: %s has other metadata (%s, expected %s): recomputing", path, stored,
                        meta)
        return _compute_and_save(path, compute, meta)


@contextlib.contextmanager
def _file_lock(path: Path):
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX)
        except OSError as exc:  # e.g. a file system without locks
            log.warning("probe embeddings: cannot lock %s (%s); computing without a lock", path, exc)
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _compute_and_save(path: Path, compute: Callable[[], dict], meta: Mapping[str, Any]) -> dict[str, Any]:
    start = time.time()
    out = compute()
    out["meta"] = {**meta, "version": CACHE_VERSION, "n": int(out["ids"]["dataset"].shape[0])}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    torch.save(out, tmp)
    os.replace(tmp, path)
    log.info("probe embeddings: wrote %s (%d rows, %.1f s)", path, out["meta"]["n"], time.time() - start)
    return out


def extract_split(encoder: nn.Module, datamodule, split: str, *, cache_dir: str | os.PathLike, data_hash: str,
                  device: str | torch.device, dtype: torch.dtype = torch.float32, refresh: bool = False,
                  model_hash: str | None = None) -> dict[str, Any]:
    """Cached embeddings of one split: :func:`load_or_compute` around :func:`compute_embeddings`."""
    model_hash = model_hash or model_digest(encoder)
    meta = {"split": split, "model": model_hash, "data": data_hash,
            "geometry": str(getattr(getattr(encoder, "geometry", None), "name", "")), "dtype": str(dtype)}
    path = cache_path(cache_dir, split, model_hash, data_hash)

    def compute() -> dict:
        log.info("probe embeddings: encoding the %s split with geometry %r on %s", split, meta["geometry"], device)
        return compute_embeddings(encoder, split_loader(datamodule, split), device=device, dtype=dtype,
                                  prepare=lambda b: datamodule.make_geometry(b, train=False))

    return load_or_compute(path, compute, meta=meta, refresh=refresh)


# ---------------------------------------------------------------------------------------------------- streams
def match_rows(ids: Mapping[str, Tensor], other: Mapping[str, Tensor], keys: Iterable[str] = MATCH_KEYS) -> Tensor:
    """For each row of ``ids``, the row of ``other`` with the same (dataset, episode, frame): (N,) int64.

    Raises KeyError naming the ids without a match, ValueError if ``other`` repeats an id (ambiguous).
    """
    keys = tuple(keys)
    a = torch.stack([ids[k].to(torch.int64) for k in keys], 1).numpy()
    b = torch.stack([other[k].to(torch.int64) for k in keys], 1).numpy()
    table: dict[tuple[int, ...], int] = {}
    for j, row in enumerate(map(tuple, b.tolist())):
        if row in table:
            raise ValueError(f"match_rows: id {dict(zip(keys, row))} appears twice in the partner cache")
        table[row] = j
    rows = [table.get(r, -1) for r in map(tuple, a.tolist())]
    missing = [i for i, j in enumerate(rows) if j < 0]
    if missing:
        show = [dict(zip(keys, a[i].tolist())) for i in missing[:5]]
        raise KeyError(f"match_rows: {len(missing)} of {len(rows)} samples have no match in the partner cache "
                       f"(by {keys}), e.g. {show}; both caches must come from the same data config and split")
    return torch.as_tensor(rows, dtype=torch.int64)


def _masked(x: Tensor, mask: Tensor | None) -> Tensor:
    """Zero-fill invalid streams: x (N, ...) with mask broadcast over x's leading dims."""
    x = x.float()
    if mask is None:
        return x
    m = mask.bool().reshape(*mask.shape, *([1] * (x.ndim - mask.ndim)))
    return torch.where(m, x, torch.zeros_like(x))


def _need(latents: Mapping[str, Tensor], key: str, ndim: int, method: str, where: str) -> Tensor:
    if key not in latents:
        raise KeyError(f"method {method!r} needs the {where} embedding {key!r}, but the cache has "
                       f"{sorted(latents)}: is the stage-1 checkpoint the right one for this method?")
    x = latents[key]
    if x.ndim != ndim:
        raise ValueError(f"method {method!r}: {where} embedding {key!r} must have {ndim} dims (N, ...), got "
                         f"{tuple(x.shape)}: is the stage-1 checkpoint the right one for this method?")
    return x


def assemble_streams(method: str, cache: Mapping[str, Any], visual_cache: Mapping[str, Any] | None = None
                     ) -> dict[str, Tensor]:
    """The probe's input streams (``streams_for(method)`` names) from cached latents; invalid streams zero-filled.

    Args:
        method: a registered method (:mod:`gala_exp.models.methods`).
        cache: this method's cache (:func:`extract_split`).
        visual_cache: OPFA only — GALA w/o PC's cache of the same split, whose visual latent OPFA is paired with
            (matched by (dataset, episode, frame), App. B).

    Returns ``{name: (N, T_m, D_m) float32}``; GALA's ``left`` and ``right`` are the same tensor.
    """
    if method not in methods.names():
        raise ValueError(f"unknown probe method {method!r}; choose one of {methods.names()}")
    layout = methods.get(method).streams
    lat = cache["latents"]
    if layout == "per_frame":
        if visual_cache is None:
            raise ValueError("method 'opfa' has no visual latent of its own: pass GALA w/o PC's cache as "
                             "visual_cache (App. B)")
        rows = match_rows(cache["ids"], visual_cache["ids"])
        vl = visual_cache["latents"]
        visual = _masked(_need(vl, "visual", 3, method, "paired visual")[rows],
                         vl.get("visual_mask")[rows] if "visual_mask" in vl else None)
        g = _masked(_need(lat, "geometric", 4, method, "OPFA"), lat.get("geometric_mask"))  # (N, 2, 2, E)
        if tuple(g.shape[1:3]) != (2, 2):
            raise ValueError(f"OPFA embedding must be (N, 2, 2, E) (start|goal, left|right), got {tuple(g.shape)}")
        streams = {"visual": visual}
        for name in OPFA_STREAMS:
            side, frame = name.split("_")
            streams[name] = g[:, ("start", "goal").index(frame), HAND_SLOTS.index(side)].unsqueeze(1)
        return streams
    if visual_cache is not None:
        raise ValueError(f"visual_cache is only for a method without a visual latent (opfa), not {method!r}")
    streams = {"visual": _masked(_need(lat, "visual", 3, method, "visual"), lat.get("visual_mask"))}
    if layout == "shared":
        shared = _masked(_need(lat, "geometric", 3, method, "shared geometric"), lat.get("geometric_mask"))
        streams.update(left=shared, right=shared)  # one bimanual latent through both hand slots (App. B)
    elif layout == "per_hand":
        for side in HAND_SLOTS:
            streams[side] = _masked(_need(lat, side, 3, method, f"{side}-hand"), lat.get(f"{side}_mask"))
    return streams


# ---------------------------------------------------------------------------------------------------- datasets
def _identity(batch):
    return batch


class CachedEmbeddings(Dataset):
    """Rows of one split for :class:`MotionProbeModule`: a batch is fetched by one gather (``__getitems__``).

    Items (and batches, with B in front) are dicts ``streams {name: (T_m, D_m)}``, ``state`` (S,), ``state_mask``
    (S,), ``motion_target`` (18,), ``motion_mask`` (3,), ``motion_dim_mask`` (18,) and the ids. Use
    :meth:`loader` (its collate function passes the gathered batch through).
    """

    def __init__(self, streams: Mapping[str, Tensor], cache: Mapping[str, Any]) -> None:
        self.streams = dict(streams)
        self.targets = {k: cache["targets"][k] for k in TARGET_KEYS}
        self.ids = {k: cache["ids"][k] for k in ID_KEYS}
        n = {int(v.shape[0]) for v in (*self.streams.values(), *self.targets.values(), *self.ids.values())}
        if len(n) != 1:
            raise ValueError(f"CachedEmbeddings: streams, targets and ids disagree on the row count: {sorted(n)}")
        self.n = n.pop()
        self.targets["motion_mask"] = self.targets["motion_mask"].bool()
        self.targets["motion_dim_mask"] = self.targets["motion_dim_mask"].bool()
        self.targets["state_mask"] = self.targets["state_mask"].bool()

    def __len__(self) -> int:
        return self.n

    def stream_shapes(self) -> dict[str, tuple[int, int]]:
        return {k: tuple(int(s) for s in v.shape[1:]) for k, v in self.streams.items()}

    def _gather(self, idx: Tensor | int) -> dict[str, Any]:
        return {"streams": {k: v[idx] for k, v in self.streams.items()},
                **{k: v[idx] for k, v in self.targets.items()}, **{k: v[idx] for k, v in self.ids.items()}}

    def __getitem__(self, i: int) -> dict[str, Any]:
        return self._gather(int(i))

    def __getitems__(self, indices: list[int]) -> dict[str, Any]:
        return self._gather(torch.as_tensor(indices, dtype=torch.int64))

    def loader(self, batch_size: int, sampler: Sampler | None = None) -> DataLoader:
        """In-process loader (the rows are in memory already); ``sampler`` None = every row once, in order."""
        return DataLoader(self, batch_size=batch_size, sampler=sampler, shuffle=False, collate_fn=_identity,
                          num_workers=0, drop_last=False)


class BalancedRowSampler(Sampler[int]):
    """Task- then episode- then row-uniform draws over cached rows, with replacement (module docstring).

    Args:
        dataset, task, episode: (N,) int64 ids of each row.
        num_samples: draws per epoch (default N).
        seed: with the epoch (``set_epoch``, which Lightning calls every epoch) it fixes the draw.

    ``weights`` (N,) float64 sums to 1: ``1 / (n_tasks * n_episodes(task) * n_rows(episode))``.
    """

    def __init__(self, dataset: Tensor, task: Tensor, episode: Tensor, num_samples: int | None = None,
                 seed: int = 0) -> None:
        d, t, e = (np.asarray(x, dtype=np.int64).reshape(-1) for x in (dataset, task, episode))
        if not (d.shape == t.shape == e.shape) or d.size == 0:
            raise ValueError(f"BalancedRowSampler: dataset, task and episode must be equal-length non-empty id "
                             f"vectors, got {d.shape}, {t.shape}, {e.shape}")
        _, task_of_row = np.unique(np.stack([d, t], 1), axis=0, return_inverse=True)
        _, ep_of_row = np.unique(np.stack([d, e], 1), axis=0, return_inverse=True)
        task_of_row, ep_of_row = task_of_row.reshape(-1), ep_of_row.reshape(-1)
        rows_per_ep = np.bincount(ep_of_row)
        # an episode belongs to one task; count each task's distinct episodes
        ep_task = np.zeros(rows_per_ep.shape[0], dtype=np.int64)
        ep_task[ep_of_row] = task_of_row
        eps_per_task = np.bincount(ep_task, minlength=int(task_of_row.max()) + 1)
        n_tasks = int((eps_per_task > 0).sum())
        w = 1.0 / (n_tasks * eps_per_task[task_of_row] * rows_per_ep[ep_of_row])
        self.weights = w / w.sum()  # sums to 1 up to rounding already
        self.num_samples = int(num_samples if num_samples is not None else d.size)
        if self.num_samples < 1:
            raise ValueError(f"BalancedRowSampler: num_samples must be >= 1, got {num_samples!r}")
        self.seed, self.epoch = int(seed), 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.num_samples

    def __iter__(self) -> Iterator[int]:
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch]))
        return iter(rng.choice(self.weights.shape[0], size=self.num_samples, p=self.weights).tolist())
