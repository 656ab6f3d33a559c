"""Samplers over a mixture of sources, each a `PairIndex` (docs/design.md §4; App. B, E-b).

Global ids follow the `torch.utils.data.ConcatDataset` convention: with `offsets = [0, len(s0), len(s0)+len(s1),
...]`, pair `p` of source `s` has global id `offsets[s] + p`. A ConcatDataset of per-source datasets whose i-th
item is pair i of that source's PairIndex is therefore indexed directly by these samplers; `decode` inverts it.

`BalancedPairSampler` (training) draws, independently for every sample::

    source  ~ Categorical(weights)            # Table VIII frame shares, uniform, or explicit
    task    ~ Uniform(tasks of that source)   # task-balanced: a task with 10x the episodes is not 10x as likely
    episode ~ Uniform(episodes of that task)  # episode-balanced: long episodes are not favoured
    pair    ~ Uniform(pairs of that episode)

*Readings*: tasks are local to a source (the same instruction in two datasets counts as two tasks); a task or
episode with no pairs (all its episodes too short) is not drawable; sampling is with replacement, `num_samples`
per epoch (default: all pairs of all sources).

DDP: the global sequence of an epoch is a pure function of (seed, epoch) — generated in fixed-size chunks, chunk c
from `SeedSequence([seed, epoch, c])` — and rank r takes positions r, r + R, r + 2R, ... of it. Its length is
padded up to a multiple of R with further draws from the same stream (or truncated down with `drop_last`), so all
ranks run the same number of steps, and the union of the ranks' shares is the first `R * len(sampler)` draws,
the same sequence for every world size. Lightning must not wrap these samplers (`Trainer(use_distributed_sampler=
False)`); it calls `set_epoch` itself.

`SequentialPairSampler` (validation/test) enumerates every pair exactly once, rank r taking a contiguous block
(consecutive pairs share episodes, which keeps video decoding sequential); block sizes differ by at most one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence

import numpy as np
import torch
from torch.utils.data import Sampler

from gala_exp.data.pairs import PairIndex

__all__ = ["BalancedPairSampler", "SequentialPairSampler", "decode_global_ids", "source_offsets"]

BALANCE_MODES = ("task", "episode", "pair")


def source_offsets(sources: Sequence[PairIndex]) -> np.ndarray:
    """(S+1,) int64 cumulative pair counts: source s owns global ids offsets[s] .. offsets[s+1]-1."""
    return np.concatenate([[0], np.cumsum([len(s) for s in sources])]).astype(np.int64)


def decode_global_ids(offsets: np.ndarray, ids: np.ndarray | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Global ids (n,) -> (source index (n,), pair id within the source (n,)), int64; IndexError out of range."""
    ids = np.asarray(ids, dtype=np.int64)
    total = int(offsets[-1])
    if ids.size and (ids.min() < 0 or ids.max() >= total):
        raise IndexError(f"global pair ids {ids[(ids < 0) | (ids >= total)][:5].tolist()} out of range [0, {total})")
    src = np.searchsorted(offsets, ids, side="right") - 1
    return src, ids - offsets[src]


def _check_sources(sources: Sequence[PairIndex], where: str) -> list[PairIndex]:
    sources = list(sources)
    if not sources:
        raise ValueError(f"{where}: no sources")
    for i, s in enumerate(sources):
        if not isinstance(s, PairIndex):
            raise TypeError(f"{where}: source {i} must be a PairIndex, got {type(s).__name__}")
    return sources


def _resolve_ddp(num_replicas: int | None, rank: int | None, where: str) -> tuple[int, int]:
    """(R, r) from the arguments, else from torch.distributed when initialised, else (1, 0)."""
    dist = torch.distributed.is_available() and torch.distributed.is_initialized()
    if num_replicas is None:
        num_replicas = torch.distributed.get_world_size() if dist else 1
    if rank is None:
        rank = torch.distributed.get_rank() if dist else 0
    if isinstance(num_replicas, bool) or not isinstance(num_replicas, (int, np.integer)) or num_replicas < 1:
        raise ValueError(f"{where}: num_replicas must be an integer >= 1, got {num_replicas!r}")
    if isinstance(rank, bool) or not isinstance(rank, (int, np.integer)) or not 0 <= rank < num_replicas:
        raise ValueError(f"{where}: rank must be an integer in [0, {num_replicas}), got {rank!r}")
    return int(num_replicas), int(rank)


class BalancedPairSampler(Sampler[int]):
    """Source-weighted, task- and episode-balanced pair sampler; DDP-aware (see the module docstring).

    Args:
        sources: S PairIndex objects; their order defines the global id offsets.
        weights: None (uniform over sources), a sequence of S non-negative weights, or a mapping source name
            (`PairIndex.table.name`) -> weight covering every source; normalised here (e.g. `Mixture.weights`).
        num_samples: draws per epoch over all ranks before padding; default the total pair count.
        seed: >= 0; with the epoch it fixes the draw.
        num_replicas, rank: DDP world size and this process's rank; default from torch.distributed, else 1 / 0.
        drop_last: truncate the epoch to a multiple of R instead of padding it up.
        balance: "task" (source -> task -> episode -> pair, the paper's), "episode" (source -> episode -> pair)
            or "pair" (uniform over the source's pairs) — the latter two for ablations.
        chunk_size: draws per RNG chunk; part of the stream's definition (changing it changes the draws).

    Yields per epoch `len(self)` global ids (Python ints).
    """

    def __init__(
        self,
        sources: Sequence[PairIndex],
        weights: Sequence[float] | Mapping[str, float] | np.ndarray | None = None,
        num_samples: int | None = None,
        *,
        seed: int = 0,
        num_replicas: int | None = None,
        rank: int | None = None,
        drop_last: bool = False,
        balance: str = "task",
        chunk_size: int = 1 << 16,
    ) -> None:
        where = "BalancedPairSampler"
        self.sources = _check_sources(sources, where)
        self.offsets = source_offsets(self.sources)
        self.weights = self._normalise_weights(weights, where)
        if balance not in BALANCE_MODES:
            raise ValueError(f"{where}: balance must be one of {BALANCE_MODES}, got {balance!r}")
        self.balance = balance
        for s, w in zip(self.sources, self.weights):
            if w > 0 and len(s) == 0:
                raise ValueError(f"{where}: source {s.table.name!r} has weight {w:.3g} but no pairs")
        if num_samples is None:
            num_samples = int(self.offsets[-1])
        if isinstance(num_samples, bool) or not isinstance(num_samples, (int, np.integer)) or num_samples < 1:
            raise ValueError(f"{where}: num_samples must be an integer >= 1, got {num_samples!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"{where}: seed must be an integer >= 0, got {seed!r}")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
            raise ValueError(f"{where}: chunk_size must be an integer >= 1, got {chunk_size!r}")
        self.num_samples = int(num_samples)
        self.seed = int(seed)
        self.chunk_size = int(chunk_size)
        self.num_replicas, self.rank = _resolve_ddp(num_replicas, rank, where)
        self.drop_last = bool(drop_last)
        per_rank = (self.num_samples // self.num_replicas if self.drop_last
                    else math.ceil(self.num_samples / self.num_replicas))
        if per_rank < 1:
            raise ValueError(
                f"{where}: num_samples={self.num_samples} with drop_last gives no sample to each of "
                f"{self.num_replicas} ranks"
            )
        self.num_samples_per_rank = per_rank
        self.total_size = per_rank * self.num_replicas
        self.epoch = 0
        self._build_tables()

    # ------------------------------------------------------------------ setup
    def _normalise_weights(self, weights, where: str) -> np.ndarray:
        names = [s.table.name for s in self.sources]
        if weights is None:
            w = np.ones(len(self.sources))
        elif isinstance(weights, Mapping):
            missing = [n for n in names if n not in weights]
            extra = [k for k in weights if k not in names]
            if missing or extra:
                raise KeyError(f"{where}: weights keys must be the source names {names}; "
                               f"missing {missing}, unknown {extra}")
            if len(set(names)) != len(names):
                raise ValueError(f"{where}: weights by name need distinct source names, got {names}")
            w = np.array([float(weights[n]) for n in names])
        else:
            w = np.asarray(weights, dtype=np.float64).reshape(-1)
            if w.shape[0] != len(self.sources):
                raise ValueError(f"{where}: {w.shape[0]} weights for {len(self.sources)} sources")
        if not np.all(np.isfinite(w)) or np.any(w < 0):
            raise ValueError(f"{where}: weights must be finite and >= 0, got {dict(zip(names, w.tolist()))}")
        if w.sum() <= 0:
            raise ValueError(f"{where}: weights sum to zero")
        w = w / w.sum()
        w.setflags(write=False)
        return w

    def _build_tables(self) -> None:
        """Flat CSR tables over all sources, so one epoch's draw is a few vectorised integer draws.

        group = a task ("task"), or the whole source ("episode"); each source owns groups
        [src_group_start, +src_group_count); group g owns grouped-episode slots [group_ep_start, +group_ep_count);
        slot e covers global ids [ep_id_start, +ep_id_count).
        """
        src_group_count, group_ep_count, ep_id_start, ep_id_count = [], [], [], []
        for s, src in enumerate(self.sources):
            pair_start = src.pair_offsets[:-1] + self.offsets[s]
            if self.balance == "task":
                order = np.argsort(src.episode_tasks, kind="stable")
                _, counts = np.unique(src.episode_tasks[order], return_counts=True)
            else:
                order = np.arange(src.num_episodes)
                counts = np.array([src.num_episodes] if src.num_episodes else [], dtype=np.int64)
            src_group_count.append(counts.shape[0])
            group_ep_count.append(counts)
            ep_id_start.append(pair_start[order])
            ep_id_count.append(src.pair_counts[order])
        self._src_group_count = np.asarray(src_group_count, dtype=np.int64)
        self._src_group_start = np.concatenate([[0], np.cumsum(self._src_group_count)[:-1]]).astype(np.int64)
        self._group_ep_count = np.concatenate(group_ep_count).astype(np.int64)
        self._group_ep_start = np.concatenate([[0], np.cumsum(self._group_ep_count)[:-1]]).astype(np.int64)
        self._ep_id_start = np.concatenate(ep_id_start).astype(np.int64)
        self._ep_id_count = np.concatenate(ep_id_count).astype(np.int64)

    # ------------------------------------------------------------------ drawing
    def _draw_chunk(self, chunk: int) -> np.ndarray:
        """Chunk `chunk` of this epoch's stream: (chunk_size,) int64 global ids.

        Every chunk is drawn whole, even the last, so an epoch is a prefix of one fixed stream: the draws do not
        depend on `num_samples`, the world size or padding.
        """
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch, chunk]))
        src = rng.choice(len(self.sources), size=self.chunk_size, p=self.weights)
        if self.balance == "pair":
            lo, hi = self.offsets[src], self.offsets[src + 1]
            return lo + rng.integers(0, hi - lo)
        group = self._src_group_start[src] + rng.integers(0, self._src_group_count[src])
        slot = self._group_ep_start[group] + rng.integers(0, self._group_ep_count[group])
        return self._ep_id_start[slot] + rng.integers(0, self._ep_id_count[slot])

    def global_indices(self) -> np.ndarray:
        """(total_size,) int64 — this epoch's whole draw, before sharding (what the ranks share)."""
        n_chunks = math.ceil(self.total_size / self.chunk_size)
        return np.concatenate([self._draw_chunk(c) for c in range(n_chunks)])[: self.total_size]

    def __iter__(self) -> Iterator[int]:
        # Chunk by chunk, keeping only this rank's positions: memory O(chunk_size), not O(epoch).
        for c in range(math.ceil(self.total_size / self.chunk_size)):
            begin = c * self.chunk_size
            n = min(self.chunk_size, self.total_size - begin)
            first = (self.rank - begin) % self.num_replicas
            if first < n:
                yield from self._draw_chunk(c)[first:n:self.num_replicas].tolist()

    def __len__(self) -> int:
        return self.num_samples_per_rank

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch's draw; call before iterating (Lightning does at every epoch start)."""
        if isinstance(epoch, bool) or not isinstance(epoch, (int, np.integer)) or epoch < 0:
            raise ValueError(f"BalancedPairSampler: epoch must be an integer >= 0, got {epoch!r}")
        self.epoch = int(epoch)

    def decode(self, ids: np.ndarray | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Global ids (n,) -> (source index (n,), pair id within that source (n,))."""
        return decode_global_ids(self.offsets, ids)


class SequentialPairSampler(Sampler[int]):
    """Every pair of every source exactly once, sharded by rank (validation / test).

    The order is global-id order, or — with `shuffle_seed` — one fixed permutation of the global ids drawn from
    that seed: the same in every epoch and every run, but with batches that mix sources and episodes. Consecutive
    pairs of one episode are near-duplicates, so a batch in id order is one slice of one motion: batch statistics
    (codebook perplexity) and across-batch diagnostics (codes shuffled between samples) would measure nothing.

    Rank r of R yields the contiguous block `[floor(r*P/R), floor((r+1)*P/R))` of the P global ids: the blocks are
    disjoint, cover every id, and differ in length by at most one. Nothing is padded, so a metric reduced across
    ranks sees each pair once; with `sync_dist` logging, a rank with one step fewer is the caller's to handle
    (pass `pad=True` to repeat the block's first ids up to `ceil(P/R)` instead, then deduplicate by identity).

    `max_total` keeps the first `max_total` ids of that order before the ranks split them, so an evaluation sees
    the same samples in total whatever the number of ranks (App. E-b's 10 batches of 32: `max_total=320`).
    """

    def __init__(
        self,
        sources: Sequence[PairIndex],
        *,
        num_replicas: int | None = None,
        rank: int | None = None,
        pad: bool = False,
        shuffle_seed: int | None = None,
        max_total: int | None = None,
    ) -> None:
        where = "SequentialPairSampler"
        self.sources = _check_sources(sources, where)
        self.offsets = source_offsets(self.sources)
        self.num_replicas, self.rank = _resolve_ddp(num_replicas, rank, where)
        pairs = int(self.offsets[-1])
        if pairs == 0:
            raise ValueError(f"{where}: the sources {[s.table.name for s in self.sources]} have no pairs")
        if max_total is not None and int(max_total) < 1:
            raise ValueError(f"{where}: max_total must be >= 1 or None, got {max_total!r}")
        total = pairs if max_total is None else min(pairs, int(max_total))
        self.begin = self.rank * total // self.num_replicas
        self.end = (self.rank + 1) * total // self.num_replicas
        self.pad = bool(pad)
        self._len = math.ceil(total / self.num_replicas) if self.pad else self.end - self.begin
        self.shuffle_seed = None if shuffle_seed is None else int(shuffle_seed)
        self._order = (None if self.shuffle_seed is None else
                       np.random.default_rng(self.shuffle_seed).permutation(pairs).astype(np.int64))

    def indices(self) -> np.ndarray:
        """(len(self),) int64 global ids of this rank."""
        ids = np.arange(self.begin, self.end, dtype=np.int64)
        if self._order is not None:
            ids = self._order[ids]
        if self.pad and ids.shape[0] < self._len:
            # An empty block (P < R) borrows id 0 so every rank still runs the same number of steps.
            fill = ids if ids.size else np.zeros(1, dtype=np.int64)
            ids = np.concatenate([ids, np.resize(fill, self._len - ids.shape[0])])
        return ids

    def __iter__(self) -> Iterator[int]:
        return iter(self.indices().tolist())

    def __len__(self) -> int:
        return self._len

    def set_epoch(self, epoch: int) -> None:
        """No-op (the order never changes); present so callers can treat both samplers alike."""

    def decode(self, ids: np.ndarray | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Global ids (n,) -> (source index (n,), pair id within that source (n,))."""
        return decode_global_ids(self.offsets, ids)
