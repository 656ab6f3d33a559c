"""Episode-level splits: disjoint, covering, deterministic, in the requested proportions."""

import numpy as np
import pytest

from gala_exp.data.episodes import EpisodeTable
from gala_exp.data.splits import PROBE_SPLIT_SAMPLES, probe_split, split_episodes


def random_table(n, seed=0, name="src", max_len=400):
    rng = np.random.default_rng(seed)
    ids = rng.choice(10 * n, size=n, replace=False)
    return EpisodeTable.from_lengths(name, 20, rng.integers(20, max_len, size=n), episode_index=ids)


def shuffled_rows(table, seed):
    perm = np.random.default_rng(seed).permutation(table.num_episodes)
    return EpisodeTable.from_lengths(table.name, table.fps, table.length[perm],
                                     episode_index=table.episode_index[perm], task_index=table.task_index[perm])


def assert_partition(splits, table):
    all_ids = np.concatenate(list(splits.values()))
    assert all_ids.shape[0] == np.unique(all_ids).shape[0], "an episode is in two splits"
    assert set(all_ids.tolist()) == set(table.episode_index.tolist())
    for ids in splits.values():
        assert np.all(np.diff(ids) > 0)


@pytest.mark.parametrize("n, n_val", [(1000, 10), (150, 2), (50, 1), (2, 1), (250, 3)])  # 2.5 rounds up to 3
def test_split_episodes_counts(n, n_val):
    table = random_table(n)
    splits = split_episodes(table)
    assert set(splits) == {"train", "val"}
    assert_partition(splits, table)
    assert splits["val"].shape[0] == n_val


def test_split_episodes_min_val_and_too_few():
    table = random_table(30)
    assert split_episodes(table, min_val_episodes=2)["val"].shape[0] == 2  # the mini corpus's setting
    assert split_episodes(table, val_fraction=0.2, min_val_episodes=2)["val"].shape[0] == 6
    with pytest.raises(ValueError, match="keep one for training"):
        split_episodes(random_table(2), min_val_episodes=2)
    with pytest.raises(ValueError, match="keep one for training"):
        split_episodes(random_table(1))
    with pytest.raises(ValueError, match="val_fraction"):
        split_episodes(table, val_fraction=1.0)
    with pytest.raises(ValueError, match="min_val_episodes"):
        split_episodes(table, min_val_episodes=0)
    with pytest.raises(ValueError, match="seed"):
        split_episodes(table, seed=-1)


def test_split_episodes_deterministic_and_order_free():
    table = random_table(500)
    a = split_episodes(table, seed=42)
    b = split_episodes(shuffled_rows(table, 1), seed=42)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    c = split_episodes(table, seed=43)
    assert not np.array_equal(a["val"], c["val"])


def test_probe_split_proportions_on_large_table():
    table = random_table(4000, seed=3)
    splits = probe_split(table)
    assert list(splits) == ["train", "val", "test"]
    assert_partition(splits, table)
    rows = {k: table.rows_of(v) for k, v in splits.items()}
    frames = np.array([table.length[rows[k]].sum() for k in ("train", "val", "test")], dtype=float)
    target = np.array(PROBE_SPLIT_SAMPLES, dtype=float) / sum(PROBE_SPLIT_SAMPLES)
    # Greedy bound: each split within ~2 episodes (< 800 frames) of its target out of ~840k frames, i.e. < 0.1%.
    assert np.all(np.abs(frames / frames.sum() - target) < 2e-3), frames / frames.sum()
    assert np.all(np.abs(frames - target * frames.sum()) <= 2 * table.length.max())


def test_probe_split_counts_pairs_when_asked():
    # Half the episodes are shorter than k+1 (no pairs); proportions must hold over pairs, not frames.
    rng = np.random.default_rng(5)
    lengths = np.where(rng.random(3000) < 0.5, rng.integers(1, 17, 3000), rng.integers(17, 200, 3000))
    table = EpisodeTable.from_lengths("probe", 20, lengths)
    splits = probe_split(table, goal_offset_s=0.8)
    assert_partition(splits, table)
    pairs = np.array([np.maximum(lengths[v] - 16, 0).sum() for v in splits.values()], dtype=float)
    target = np.array(PROBE_SPLIT_SAMPLES, dtype=float) / sum(PROBE_SPLIT_SAMPLES)
    assert np.all(np.abs(pairs / pairs.sum() - target) < 3e-3), pairs / pairs.sum()


def test_probe_split_small_tables_keep_every_split_non_empty():
    for seed in range(20):
        table = random_table(3, seed=seed)
        splits = probe_split(table, seed=seed)
        assert_partition(splits, table)
        assert all(v.shape[0] == 1 for v in splits.values())
    with pytest.raises(ValueError, match="non-empty splits"):
        probe_split(random_table(2))
    with pytest.raises(ValueError, match="non-empty splits"):  # only 2 episodes have any pair
        probe_split(EpisodeTable.from_lengths("x", 20, [40, 40, 3, 3]), goal_offset_s=0.8)


def test_probe_split_deterministic_order_free_and_custom():
    table = random_table(600, seed=9)
    a = probe_split(table, seed=42)
    b = probe_split(shuffled_rows(table, 2), seed=42)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["test"], probe_split(table, seed=43)["test"])
    two = probe_split(table, fractions=(1, 1), names=("a", "b"))
    sizes = [table.length[table.rows_of(v)].sum() for v in two.values()]
    assert abs(sizes[0] - sizes[1]) <= 2 * table.length.max()
    with pytest.raises(ValueError, match="fractions"):
        probe_split(table, fractions=(1, 0, 1))
    with pytest.raises(ValueError, match="names"):
        probe_split(table, fractions=(1, 1, 1), names=("a", "b"))
    with pytest.raises(ValueError, match="distinct"):
        probe_split(table, fractions=(1, 1), names=("a", "a"))
