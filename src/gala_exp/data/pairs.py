"""(t, t+k) start/goal pairs within episodes (docs/design.md §4).

The goal frame lies `goal_offset_s` seconds after the start frame, converted per source fps:
`k = max(1, round_half_up(goal_offset_s * fps))`. *Reading*: the appendix does not state the offset; the default
0.8 s is 16 steps at 20 fps, the length of the stage-2 action chunk. Pairs never cross an episode boundary, so an
episode of length L gives the starts t = 0, stride, 2*stride, ... with t + k <= L - 1; an episode shorter than
k + 1 frames gives none and is listed in `PairIndex.dropped_episodes` (and logged), never dropped silently.

Pairs are indexed lazily: a `PairIndex` stores per-episode counts and offsets, O(E) memory, and decodes a pair id
into (episode, t, t+k) with a binary search — DROID's 27M frames would otherwise need ~650 MB of int64 per index.
Pair ids are ordered by episode id, then by t.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from gala_exp.data.episodes import EpisodeTable, _int_array

__all__ = ["EpisodeTable", "Pair", "PairIndex", "goal_offset_steps"]

log = logging.getLogger(__name__)

DEFAULT_GOAL_OFFSET_S = 0.8


def goal_offset_steps(goal_offset_s: float, fps: float) -> int:
    """Goal offset in frames: `max(1, round(goal_offset_s * fps))`, rounding halves up (2.5 -> 3).

    Halves round up rather than to even (Python's `round`) so the step count grows monotonically with the offset;
    a 1e-9 slack absorbs float error such as 0.35 * 10 = 3.4999999999999996.
    """
    try:
        offset, rate = float(goal_offset_s), float(fps)
    except (TypeError, ValueError):
        raise ValueError(f"goal_offset_s and fps must be numbers, got {goal_offset_s!r}, {fps!r}") from None
    if not math.isfinite(offset) or offset <= 0:
        raise ValueError(f"goal_offset_s must be finite and > 0 seconds, got {goal_offset_s!r}")
    if not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"fps must be finite and > 0, got {fps!r}")
    return max(1, int(math.floor(offset * rate + 0.5 + 1e-9)))


class Pair(NamedTuple):
    """One start/goal pair: the dataset's episode id and the frame indices within that episode."""

    episode: int
    start: int
    goal: int


class PairIndex:
    """All (episode, t, t+k) pairs of one source, or of a subset of its episodes (a split).

    Args:
        table: the source's episodes.
        goal_offset_s: goal offset in seconds, > 0 (see the module docstring for the reading).
        stride: keep every `stride`-th start frame, >= 1.
        episodes: episode ids to index (e.g. a split's train ids); None = all. Unknown ids raise KeyError,
            repeated ids ValueError.

    Attributes (E' = indexed episodes that give at least one pair, P = pairs):
        table, goal_offset_s, stride, k (goal offset in frames).
        episodes: (E',) int64 episode ids, ascending.
        episode_tasks: (E',) int64 task id of each.
        episode_lengths: (E',) int64 frames of each.
        pair_counts: (E',) int64 pairs of each, >= 1.
        pair_offsets: (E'+1,) int64 — pairs of episodes[i] have ids pair_offsets[i] .. pair_offsets[i+1]-1.
        dropped_episodes: (D,) int64 ids of indexed episodes shorter than k+1 frames (no pairs), ascending.
    """

    def __init__(
        self,
        table: EpisodeTable,
        goal_offset_s: float = DEFAULT_GOAL_OFFSET_S,
        *,
        stride: int = 1,
        episodes: Sequence[int] | np.ndarray | None = None,
    ) -> None:
        if not isinstance(table, EpisodeTable):
            raise TypeError(f"PairIndex: table must be an EpisodeTable, got {type(table).__name__}")
        if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
            raise ValueError(f"PairIndex {table.name!r}: stride must be an integer >= 1, got {stride!r}")
        self.table = table
        self.goal_offset_s = float(goal_offset_s)
        self.stride = int(stride)
        try:
            self.k = goal_offset_steps(goal_offset_s, table.fps)
        except ValueError as err:
            raise ValueError(f"PairIndex {table.name!r}: {err}") from None

        if episodes is None:
            rows = table.order()
        else:
            ids = _int_array("episodes", episodes, what=f"PairIndex {table.name!r}")
            uniq, counts = np.unique(ids, return_counts=True)
            if np.any(counts > 1):
                raise ValueError(f"PairIndex {table.name!r}: episodes repeated: {uniq[counts > 1][:10].tolist()}")
            rows = table.rows_of(uniq)  # uniq is ascending, so rows follow episode-id order

        ep = table.episode_index[rows]
        length = table.length[rows]
        # Starts t in [0, L-k-1] stepping by stride: ceil((L-k)/stride) of them when L > k.
        span = length - self.k
        counts = np.where(span > 0, (span + self.stride - 1) // self.stride, 0)
        keep = counts > 0

        self.episodes = _frozen(ep[keep])
        self.episode_tasks = _frozen(table.task_index[rows][keep])
        self.episode_lengths = _frozen(length[keep])
        self.pair_counts = _frozen(counts[keep])
        self.pair_offsets = _frozen(np.concatenate([[0], np.cumsum(self.pair_counts)]).astype(np.int64))
        self.dropped_episodes = _frozen(ep[~keep])
        if self.dropped_episodes.size:
            log.warning(
                "PairIndex %r: %d of %d episodes are shorter than k+1 = %d frames and give no pairs "
                "(first ids: %s)", table.name, self.dropped_episodes.size, ep.size, self.k + 1,
                self.dropped_episodes[:5].tolist(),
            )

    # ------------------------------------------------------------------ size
    def __len__(self) -> int:
        return int(self.pair_offsets[-1])

    @property
    def num_episodes(self) -> int:
        """Episodes that give at least one pair (E')."""
        return int(self.episodes.shape[0])

    @property
    def num_dropped_frames(self) -> int:
        """Frames of the dropped episodes."""
        rows = self.table.rows_of(self.dropped_episodes)
        return int(self.table.length[rows].sum())

    # ------------------------------------------------------------------ decoding
    def locate(self, ids: np.ndarray | Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """Pair ids (n,) -> (position in `episodes` (n,), pair rank within that episode (n,)), both int64.

        Negative ids are not accepted here (unlike `__getitem__`); out-of-range ids raise IndexError.
        """
        ids = np.asarray(ids, dtype=np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= len(self)):
            bad = ids[(ids < 0) | (ids >= len(self))][:5].tolist()
            raise IndexError(f"PairIndex {self.table.name!r}: pair ids {bad} out of range [0, {len(self)})")
        pos = np.searchsorted(self.pair_offsets, ids, side="right") - 1
        return pos, ids - self.pair_offsets[pos]

    def decode(self, ids: np.ndarray | Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pair ids (n,) -> (episode id (n,), start frame t (n,), goal frame t+k (n,)), int64, vectorised."""
        pos, rank = self.locate(ids)
        start = rank * self.stride
        return self.episodes[pos], start, start + self.k

    def __getitem__(self, i: int) -> Pair:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"PairIndex indices must be integers, got {type(i).__name__}; use decode() for arrays")
        n = len(self)
        j = int(i) + n if i < 0 else int(i)
        if not 0 <= j < n:
            raise IndexError(f"PairIndex {self.table.name!r}: pair {i} out of range for {n} pairs")
        ep, start, goal = self.decode([j])
        return Pair(int(ep[0]), int(start[0]), int(goal[0]))

    def pairs_of_episode(self, episode: int) -> np.ndarray:
        """(n, 2) int64 (t, t+k) of one episode id, in pair-id order; (0, 2) for a dropped episode.

        KeyError for an id this index does not cover (outside the table or the `episodes` subset).
        """
        pos = np.searchsorted(self.episodes, episode)
        if pos < self.episodes.shape[0] and self.episodes[pos] == episode:
            start = np.arange(self.pair_counts[pos], dtype=np.int64) * self.stride
            return np.stack([start, start + self.k], axis=1)
        if np.any(self.dropped_episodes == episode):
            return np.zeros((0, 2), dtype=np.int64)
        raise KeyError(f"PairIndex {self.table.name!r} does not index episode {episode}")

    def pair_ids_of_episode(self, episode: int) -> np.ndarray:
        """(n,) int64 pair ids of one episode id (empty for a dropped one)."""
        pos = np.searchsorted(self.episodes, episode)
        if pos < self.episodes.shape[0] and self.episodes[pos] == episode:
            return np.arange(self.pair_offsets[pos], self.pair_offsets[pos + 1], dtype=np.int64)
        self.pairs_of_episode(episode)  # raises KeyError unless dropped
        return np.zeros(0, dtype=np.int64)

    def as_arrays(self) -> np.ndarray:
        """(P, 3) int64 [episode, t, t+k] of every pair — materialised, so for small indices and tests."""
        return np.stack(self.decode(np.arange(len(self))), axis=1)

    def __repr__(self) -> str:
        return (f"PairIndex(source={self.table.name!r}, k={self.k}, stride={self.stride}, pairs={len(self)}, "
                f"episodes={self.num_episodes}, dropped_episodes={self.dropped_episodes.size})")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.int64)
    a.setflags(write=False)
    return a
