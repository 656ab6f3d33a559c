"""The per-source episode table that pair indexing, splits and sampling work on.

An `EpisodeTable` is the small description of one source's episodes: ids, lengths in frames and one task per
episode. It never reads files; the DataModule maps a LeRobot dataset's episodes table (`meta/episodes.jsonl` for
v2.x, `meta/episodes/*.parquet` for v3.0) to it, e.g.::

    table = EpisodeTable.from_task_lists("robocasa_gr1", fps=20, lengths=[416, 470],
                                         tasks=[["pick the squash ...", "valid"], ["pick the ketchup ...", "valid"]])

*Reading*: the samplers balance over one task per episode. LeRobot episodes may list several task strings (GR00T's
RoboCasa-GR1 data lists the instruction, then a "valid" annotation); we take the first, which is the instruction
in every schema we have seen.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["EpisodeTable"]


def _int_array(name: str, values, *, what: str) -> np.ndarray:
    """1-D int64 read-only copy of `values`; ValueError naming `name`/`what` for non-integral input."""
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{what}: {name} must be 1-D, got shape {arr.shape}")
    if arr.size and not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.bool_)):
        if not np.issubdtype(arr.dtype, np.floating) or not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise ValueError(f"{what}: {name} must hold integers, got dtype {arr.dtype}")
    out = arr.astype(np.int64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class EpisodeTable:
    """One source's episodes (E = number of episodes).

    Attributes:
        name: source name (e.g. "droid"); used in error messages and by the mixture.
        fps: frames per second of the source, > 0.
        episode_index: (E,) int64 — the dataset's own episode ids, unique, >= 0 (not necessarily contiguous).
        length: (E,) int64 — frames per episode, >= 0.
        task_index: (E,) int64 — one task id per episode, >= 0, local to this source.
        task_names: optional tuple of task strings indexed by task id (len > max task_index).

    Arrays are read-only copies. Row order is whatever the caller gave; every consumer (pairs, splits, samplers)
    sorts by `episode_index` first so results do not depend on it.
    """

    name: str
    fps: float
    episode_index: np.ndarray
    length: np.ndarray
    task_index: np.ndarray
    task_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"EpisodeTable: name must be a non-empty string, got {self.name!r}")
        what = f"EpisodeTable {self.name!r}"
        try:
            fps = float(self.fps)
        except (TypeError, ValueError):
            raise ValueError(f"{what}: fps must be a number, got {self.fps!r}") from None
        if not math.isfinite(fps) or fps <= 0:
            raise ValueError(f"{what}: fps must be finite and > 0, got {self.fps!r}")
        object.__setattr__(self, "fps", fps)
        for field in ("episode_index", "length", "task_index"):
            object.__setattr__(self, field, _int_array(field, getattr(self, field), what=what))
        n = self.episode_index.shape[0]
        for field in ("length", "task_index"):
            if getattr(self, field).shape[0] != n:
                raise ValueError(
                    f"{what}: {field} has {getattr(self, field).shape[0]} entries, episode_index has {n}"
                )
        for field in ("episode_index", "length", "task_index"):
            arr = getattr(self, field)
            if arr.size and arr.min() < 0:
                bad = int(self.episode_index[np.argmin(arr)])
                raise ValueError(f"{what}: {field} must be >= 0, got {int(arr.min())} (episode {bad})")
        uniq, counts = np.unique(self.episode_index, return_counts=True)
        if np.any(counts > 1):
            raise ValueError(f"{what}: duplicate episode ids {uniq[counts > 1][:10].tolist()}")
        if self.task_names is not None:
            names = tuple(self.task_names)
            if not all(isinstance(t, str) for t in names):
                raise ValueError(f"{what}: task_names must be strings")
            if self.task_index.size and int(self.task_index.max()) >= len(names):
                raise ValueError(
                    f"{what}: task_index {int(self.task_index.max())} has no name (only {len(names)} task_names)"
                )
            object.__setattr__(self, "task_names", names)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_lengths(
        cls,
        name: str,
        fps: float,
        lengths: Sequence[int] | np.ndarray,
        *,
        episode_index: Sequence[int] | np.ndarray | None = None,
        task_index: Sequence[int] | np.ndarray | None = None,
        task_names: Sequence[str] | None = None,
    ) -> EpisodeTable:
        """Table from plain arrays: `lengths (E,)`; ids default to 0..E-1, tasks to 0 for every episode."""
        lengths = np.asarray(lengths)
        n = lengths.shape[0] if lengths.ndim == 1 else -1
        if n < 0:
            raise ValueError(f"EpisodeTable {name!r}: lengths must be 1-D, got shape {lengths.shape}")
        ep = np.arange(n) if episode_index is None else episode_index
        task = np.zeros(n, dtype=np.int64) if task_index is None else task_index
        return cls(
            name=name,
            fps=fps,
            episode_index=ep,
            length=lengths,
            task_index=task,
            task_names=None if task_names is None else tuple(task_names),
        )

    @classmethod
    def from_task_lists(
        cls,
        name: str,
        fps: float,
        lengths: Sequence[int] | np.ndarray,
        tasks: Sequence[str | Sequence[str]],
        *,
        episode_index: Sequence[int] | np.ndarray | None = None,
        task_vocab: Sequence[str] | Mapping[str, int] | None = None,
    ) -> EpisodeTable:
        """Table from per-episode task strings, as LeRobot's episodes table stores them.

        Args:
            lengths: (E,) frames per episode.
            tasks: E entries, each a task string or a list of them (the first is used, see the module docstring).
            task_vocab: the dataset's task table — a sequence whose position is the task id, or a mapping
                task string -> id (LeRobot's `tasks.jsonl` / `tasks.parquet`). Without it ids are assigned in
                order of first appearance. A task missing from the vocabulary raises KeyError.
        """
        lengths = np.asarray(lengths)
        if len(tasks) != len(lengths):
            raise ValueError(f"EpisodeTable {name!r}: {len(tasks)} task entries for {len(lengths)} episodes")
        first: list[str] = []
        for i, entry in enumerate(tasks):
            if isinstance(entry, str):
                first.append(entry)
            elif len(entry) == 0:
                raise ValueError(f"EpisodeTable {name!r}: episode row {i} has no task")
            else:
                first.append(str(entry[0]))
        if task_vocab is None:
            vocab: dict[str, int] = {}
            for t in first:
                vocab.setdefault(t, len(vocab))
        elif isinstance(task_vocab, Mapping):
            vocab = {str(k): int(v) for k, v in task_vocab.items()}
        else:
            vocab = {str(t): i for i, t in enumerate(task_vocab)}
        try:
            task_index = np.array([vocab[t] for t in first], dtype=np.int64)
        except KeyError as err:
            raise KeyError(f"EpisodeTable {name!r}: task {err.args[0]!r} is not in task_vocab") from None
        size = max(vocab.values(), default=-1) + 1
        names = [""] * size
        for t, i in vocab.items():
            names[i] = t
        return cls.from_lengths(name, fps, lengths, episode_index=episode_index, task_index=task_index,
                                task_names=names)

    # ------------------------------------------------------------------ views
    @property
    def num_episodes(self) -> int:
        return int(self.episode_index.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.length.sum())

    def order(self) -> np.ndarray:
        """(E,) int64 row positions sorting the table by episode id (the canonical order of every consumer)."""
        return np.argsort(self.episode_index, kind="stable")

    def rows_of(self, episodes: Sequence[int] | np.ndarray) -> np.ndarray:
        """(n,) row positions of the given episode ids; KeyError naming ids the table does not hold."""
        episodes = _int_array("episodes", episodes, what=f"EpisodeTable {self.name!r}")
        order = self.order()
        sorted_ids = self.episode_index[order]
        pos = np.searchsorted(sorted_ids, episodes)
        pos_c = np.minimum(pos, max(sorted_ids.shape[0] - 1, 0))
        found = (pos < sorted_ids.shape[0]) & (sorted_ids[pos_c] == episodes) if sorted_ids.size else np.zeros(
            episodes.shape, dtype=bool
        )
        if not np.all(found):
            raise KeyError(f"EpisodeTable {self.name!r} has no episodes {episodes[~found][:10].tolist()}")
        return order[pos_c]

    def __len__(self) -> int:
        return self.num_episodes

    def __repr__(self) -> str:
        n_tasks = int(np.unique(self.task_index).size)
        return (f"EpisodeTable(name={self.name!r}, fps={self.fps:g}, episodes={self.num_episodes}, "
                f"frames={self.num_frames}, tasks={n_tasks})")
