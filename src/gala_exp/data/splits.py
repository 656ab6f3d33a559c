"""Episode-level splits: whole episodes go to one split, so no frame of a validation episode is seen in training.

Two splitters, both deterministic per seed and independent of the table's row order (episodes are sorted by id
before the seeded shuffle):

- `split_episodes`: stage 1 / stage 2 — "1% of each dataset for validation, seed 42" (App. E-b). *Reading*: the
  fraction counts episodes, not frames; call it once per source.
- `probe_split`: the motion probe's train/val/test in the paper's proportions 43,580 / 7,008 / 6,884 of 57,472
  samples (App. B), assigning whole episodes greedily so the frame (or pair) counts approach those proportions.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from gala_exp.data.episodes import EpisodeTable
from gala_exp.data.pairs import goal_offset_steps

__all__ = ["PROBE_SPLIT_SAMPLES", "probe_split", "split_episodes"]

# App. B: the probe's common evaluation intersection, split at the episode level.
PROBE_SPLIT_SAMPLES = (43_580, 7_008, 6_884)


def _check_seed(seed: int, where: str) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"{where}: seed must be an integer >= 0, got {seed!r}")
    return int(seed)


def _shuffled_ids(table: EpisodeTable, seed: int) -> np.ndarray:
    """(E,) episode ids sorted, then permuted by `seed` — the same for any row order of the table."""
    ids = np.sort(table.episode_index)
    return ids[np.random.default_rng(seed).permutation(ids.shape[0])]


def split_episodes(
    table: EpisodeTable,
    val_fraction: float = 0.01,
    seed: int = 42,
    min_val_episodes: int = 1,
    denoised_fraction: float = 0.0,
) -> dict[str, np.ndarray]:
    """Split one source's episodes into train and validation (and, with ``denoised_fraction``, a denoised split).

    `n_val = max(min_val_episodes, round_half_up(val_fraction * E))` episodes, chosen by a seeded shuffle, go to
    validation; the rest to training. With `denoised_fraction` > 0 (App. E-b: "additionally sample 0.1% for
    denoised validation"), the next `max(1, round_half_up(denoised_fraction * E))` episodes of the same shuffle
    form the "denoised" split (*reading*: disjoint from both, counted in episodes as the 1% is); the validation
    split is the same with or without it.

    Args:
        table: the source's episodes (E of them).
        val_fraction: fraction of episodes for validation, in [0, 1).
        seed: shuffle seed, >= 0 (42 in the paper).
        min_val_episodes: validation never has fewer episodes, >= 1 (the mini corpus asks for 2).
        denoised_fraction: fraction of episodes for the denoised split, in [0, 1); 0: none.

    Returns:
        {"train": (E - n_val,) int64, "val": (n_val,) int64} episode ids, each ascending; with a denoised split
        also "denoised": (n_den,) int64, and train has E - n_val - n_den.

    Raises:
        ValueError: bad arguments, or too few episodes to keep at least one for training.
    """
    where = f"split_episodes({table.name!r})"
    seed = _check_seed(seed, where)
    if not (isinstance(val_fraction, (int, float, np.floating)) and 0.0 <= float(val_fraction) < 1.0):
        raise ValueError(f"{where}: val_fraction must be in [0, 1), got {val_fraction!r}")
    if isinstance(min_val_episodes, bool) or not isinstance(min_val_episodes, (int, np.integer)) \
            or min_val_episodes < 1:
        raise ValueError(f"{where}: min_val_episodes must be an integer >= 1, got {min_val_episodes!r}")
    if not (isinstance(denoised_fraction, (int, float, np.floating)) and 0.0 <= float(denoised_fraction) < 1.0):
        raise ValueError(f"{where}: denoised_fraction must be in [0, 1), got {denoised_fraction!r}")
    n = table.num_episodes
    n_val = max(int(min_val_episodes), int(math.floor(float(val_fraction) * n + 0.5)))
    n_den = max(1, int(math.floor(float(denoised_fraction) * n + 0.5))) if denoised_fraction > 0 else 0
    if n_val + n_den >= n:
        raise ValueError(
            f"{where}: {n} episodes cannot give {n_val} validation and {n_den} denoised episodes and keep one for "
            f"training (val_fraction={val_fraction}, min_val_episodes={min_val_episodes}, "
            f"denoised_fraction={denoised_fraction})"
        )
    ids = _shuffled_ids(table, seed)
    out = {"val": np.sort(ids[:n_val]), "train": np.sort(ids[n_val + n_den:])}
    if n_den:
        out["denoised"] = np.sort(ids[n_val:n_val + n_den])
    return out


def probe_split(
    table: EpisodeTable,
    fractions: Sequence[float] = PROBE_SPLIT_SAMPLES,
    seed: int = 42,
    *,
    names: Sequence[str] = ("train", "val", "test"),
    goal_offset_s: float | None = None,
    stride: int = 1,
) -> dict[str, np.ndarray]:
    """Assign whole episodes to splits so that their sample counts approach `fractions` (normalised).

    Procedure (deterministic per seed): sort episodes by id, shuffle with `seed`; the first S episodes with a
    non-zero count seed the S splits, one each in `names` order, so every split is non-empty; every other episode,
    in shuffled order, goes to the split with the largest remaining deficit `target_s - count_s` (ties to the
    earlier name), where `target_s = fraction_s * total`. Each split ends within about two episodes' worth of its
    target, so the proportions are close once episodes are short relative to the smallest split.

    Args:
        table: the probe source's episodes (E >= S).
        fractions: S > 1 positive split sizes, normalised here; default App. B's 43,580 / 7,008 / 6,884.
        seed: shuffle seed, >= 0.
        names: S distinct split names.
        goal_offset_s: None counts frames per episode; a value counts (t, t+k) pairs at `stride` as `PairIndex`
            would make them (`ceil((L - k) / stride)`, 0 for short episodes).
        stride: start-frame stride for the pair count.

    Returns:
        {name: (E_s,) int64 episode ids, ascending}; the splits are disjoint and cover every episode (episodes
        with a zero count land wherever the greedy puts them — they add no samples).
    """
    where = f"probe_split({table.name!r})"
    seed = _check_seed(seed, where)
    names = tuple(names)
    frac = np.asarray(fractions, dtype=np.float64).reshape(-1)
    if len(names) != frac.shape[0] or len(names) < 2:
        raise ValueError(f"{where}: need >= 2 fractions and as many names, got {frac.tolist()} and {names}")
    if len(set(names)) != len(names):
        raise ValueError(f"{where}: split names must be distinct, got {names}")
    if not np.all(np.isfinite(frac)) or np.any(frac <= 0):
        raise ValueError(f"{where}: fractions must be finite and > 0, got {frac.tolist()}")
    frac = frac / frac.sum()

    ids = _shuffled_ids(table, seed)
    length = table.length[table.rows_of(ids)]
    if goal_offset_s is None:
        weight = length
    else:
        if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
            raise ValueError(f"{where}: stride must be an integer >= 1, got {stride!r}")
        k = goal_offset_steps(goal_offset_s, table.fps)
        weight = np.maximum(length - k + stride - 1, 0) // stride
    positive = np.flatnonzero(weight > 0)
    if positive.shape[0] < len(names):
        unit = "frames" if goal_offset_s is None else "pairs"
        raise ValueError(
            f"{where}: {positive.shape[0]} episodes with {unit} cannot fill {len(names)} non-empty splits"
        )

    target = frac * float(weight.sum())
    count = np.zeros(len(names), dtype=np.float64)
    assign = np.full(ids.shape[0], -1, dtype=np.int64)
    assign[positive[: len(names)]] = np.arange(len(names))
    count += weight[positive[: len(names)]]
    for i in np.flatnonzero(assign < 0):
        s = int(np.argmax(target - count))  # argmax breaks ties towards the earlier split
        assign[i] = s
        count[s] += weight[i]
    return {name: np.sort(ids[assign == s]) for s, name in enumerate(names)}
