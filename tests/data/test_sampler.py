"""Balanced and sequential pair samplers: balance, weights, DDP sharding and determinism.

References are built independently: every pair of every source is enumerated in plain Python in the documented
global order (source, then episode id, then start frame), and observed frequencies are compared with the
closed-form probabilities of the sampling scheme by chi-square tests at fixed seeds.
"""

import numpy as np
import pytest
import torch
from scipy.stats import chisquare
from torch.utils.data import ConcatDataset, DataLoader, Dataset

from gala_exp.data.episodes import EpisodeTable
from gala_exp.data.pairs import PairIndex
from gala_exp.data.sampler import BalancedPairSampler, SequentialPairSampler

K = 16  # 0.8 s at 20 fps


def enumerate_pairs(tables):
    """[(source, episode id, task, t)] for every pair, in the ConcatDataset order of the sources."""
    out = []
    for s, table in enumerate(tables):
        rows = sorted(zip(table.episode_index.tolist(), table.length.tolist(), table.task_index.tolist()))
        for ep, length, task in rows:
            for t in range(0, length - K):
                out.append((s, ep, task, t))
    return out


def skewed_table(name="skewed", n_big=100, len_big=200, n_small=10, len_small=36):
    """Task 0: n_big long episodes; task 1: n_small short ones (10x fewer episodes, ~90x fewer pairs)."""
    lengths = [len_big] * n_big + [len_small] * n_small
    tasks = [0] * n_big + [1] * n_small
    ids = np.random.default_rng(0).permutation(len(lengths)) * 2 + 5  # shuffled, non-contiguous ids
    return EpisodeTable.from_lengths(name, 20, lengths, episode_index=ids, task_index=tasks)


def draws(sampler, epoch=0):
    sampler.set_epoch(epoch)
    return np.fromiter(iter(sampler), dtype=np.int64)


def test_task_then_episode_then_pair_balance():
    table = skewed_table()
    ref = enumerate_pairs([table])
    sampler = BalancedPairSampler([PairIndex(table, 0.8)], num_samples=200_000, seed=1)
    ids = draws(sampler)
    assert ids.shape == (200_000,)
    task = np.array([ref[i][2] for i in ids])
    ep = np.array([ref[i][1] for i in ids])
    # Tasks: 0.5 each (binomial sd 0.0011); by episodes it would be 0.91/0.09, by pairs 0.99/0.01.
    assert abs(np.mean(task == 1) - 0.5) < 0.006
    # Episodes within each task: uniform.
    for t in (0, 1):
        _, counts = np.unique(ep[task == t], return_counts=True)
        assert counts.shape[0] == (100 if t == 0 else 10)
        assert chisquare(counts).pvalue > 1e-4
    # Pairs within one short episode: uniform over its 20 starts.
    one = ep[task == 1][0]
    starts = np.array([ref[i][3] for i in ids[ep == one]])
    assert chisquare(np.bincount(starts, minlength=20)).pvalue > 1e-4


def test_source_weights_respected():
    tables = [EpisodeTable.from_lengths("a", 20, [40] * 3), EpisodeTable.from_lengths("b", 20, [500] * 50),
              EpisodeTable.from_lengths("c", 10, [30] * 7)]
    sources = [PairIndex(t, 0.8) for t in tables]
    weights = np.array([0.6, 0.3, 0.1])
    n = 60_000
    sampler = BalancedPairSampler(sources, weights * 7.0, num_samples=n, seed=3)  # unnormalised on purpose
    src, pair = sampler.decode(draws(sampler))
    counts = np.bincount(src, minlength=3)
    assert chisquare(counts, weights * n).pvalue > 1e-4
    assert np.all(pair < np.array([len(s) for s in sources])[src])
    # Mapping form by source name; zero weight never drawn.
    sampler = BalancedPairSampler(sources, {"a": 1.0, "b": 0.0, "c": 1.0}, num_samples=5000, seed=3)
    src, _ = sampler.decode(draws(sampler))
    assert set(src.tolist()) == {0, 2}


def test_episode_and_pair_balance_modes():
    table = skewed_table()
    ref = enumerate_pairs([table])
    n = 100_000
    by_ep = draws(BalancedPairSampler([PairIndex(table, 0.8)], num_samples=n, seed=2, balance="episode"))
    task = np.array([ref[i][2] for i in by_ep])
    assert abs(np.mean(task == 1) - 10 / 110) < 0.006  # episodes uniform over the whole source
    by_pair = draws(BalancedPairSampler([PairIndex(table, 0.8)], num_samples=n, seed=2, balance="pair"))
    counts = np.bincount(by_pair, minlength=len(ref))
    assert chisquare(counts).pvalue > 1e-4  # uniform over every pair


def test_ids_index_a_concat_dataset():
    """The global ids are ConcatDataset indices: decoding agrees with what ConcatDataset returns."""

    class Tagged(Dataset):
        def __init__(self, s, index):
            self.s, self.index = s, index

        def __len__(self):
            return len(self.index)

        def __getitem__(self, i):
            return torch.tensor([self.s, i, *self.index[i]])

    tables = [skewed_table("x", 5, 40, 2, 20), EpisodeTable.from_lengths("y", 20, [30, 60])]
    sources = [PairIndex(t, 0.8) for t in tables]
    sampler = BalancedPairSampler(sources, num_samples=64, seed=0)
    loader = DataLoader(ConcatDataset([Tagged(s, p) for s, p in enumerate(sources)]), batch_size=16,
                        sampler=sampler)
    got = torch.cat(list(loader)).numpy()
    sampler_src, sampler_pair = sampler.decode(sampler.global_indices())
    assert np.array_equal(got[:, 0], sampler_src) and np.array_equal(got[:, 1], sampler_pair)
    ref = enumerate_pairs(tables)
    ids = sampler.global_indices()
    assert [(r[0], r[1], r[3]) for r in (ref[i] for i in ids)] == [tuple(x) for x in got[:, [0, 2, 3]].tolist()]


@pytest.mark.parametrize("drop_last", [False, True])
def test_rank_shards_partition_the_global_draw(drop_last):
    sources = [PairIndex(skewed_table(), 0.8), PairIndex(EpisodeTable.from_lengths("b", 20, [50] * 4), 0.8)]
    n, world = 1000, 3
    shards = [BalancedPairSampler(sources, [0.5, 0.5], n, seed=7, num_replicas=world, rank=r,
                                  drop_last=drop_last, chunk_size=7) for r in range(world)]
    per_rank = 333 if drop_last else 334
    lists = [draws(s, epoch=2) for s in shards]
    assert all(len(s) == per_rank and x.shape == (per_rank,) for s, x in zip(shards, lists))
    # Rank r holds positions r, r+R, ... of one global sequence, the same one a single process draws.
    single = BalancedPairSampler(sources, [0.5, 0.5], per_rank * world, seed=7, num_replicas=1, rank=0,
                                 chunk_size=7)
    global_seq = draws(single, epoch=2)
    interleaved = np.empty(per_rank * world, dtype=np.int64)
    for r, x in enumerate(lists):
        interleaved[r::world] = x
    assert np.array_equal(interleaved, global_seq)
    assert np.array_equal(shards[0].global_indices(), global_seq)
    # The epoch is a prefix of one stream: a shorter epoch is the start of a longer one.
    shorter = BalancedPairSampler(sources, [0.5, 0.5], 500, seed=7, num_replicas=1, rank=0, chunk_size=7)
    assert np.array_equal(draws(shorter, epoch=2), global_seq[:500])


def test_determinism_and_epochs():
    sources = [PairIndex(skewed_table(), 0.8)]
    a = draws(BalancedPairSampler(sources, num_samples=2000, seed=11), epoch=4)
    b = draws(BalancedPairSampler(sources, num_samples=2000, seed=11), epoch=4)
    assert np.array_equal(a, b)
    sampler = BalancedPairSampler(sources, num_samples=2000, seed=11)
    e0, e1 = draws(sampler, 0), draws(sampler, 1)
    assert not np.array_equal(e0, e1)
    assert np.array_equal(draws(sampler, 4), a)  # returning to an epoch reproduces it
    assert not np.array_equal(draws(BalancedPairSampler(sources, num_samples=2000, seed=12), 4), a)


def test_defaults_and_errors():
    table = skewed_table()
    index = PairIndex(table, 0.8)
    sampler = BalancedPairSampler([index])
    assert not torch.distributed.is_initialized()
    assert (sampler.num_replicas, sampler.rank) == (1, 0)
    assert len(sampler) == len(index)  # default epoch: as many draws as pairs
    empty = PairIndex(EpisodeTable.from_lengths("empty", 20, [3, 4]), 0.8)
    with pytest.raises(ValueError, match="'empty'.*no pairs"):
        BalancedPairSampler([index, empty], [1.0, 1.0])
    assert len(BalancedPairSampler([index, empty], [1.0, 0.0])) == len(index)
    with pytest.raises(ValueError, match="weights"):
        BalancedPairSampler([index], [-1.0])
    with pytest.raises(ValueError, match="zero"):
        BalancedPairSampler([index], [0.0])
    with pytest.raises(ValueError, match="2 weights for 1"):
        BalancedPairSampler([index], [0.5, 0.5])
    with pytest.raises(KeyError, match="missing"):
        BalancedPairSampler([index], {"other": 1.0})
    with pytest.raises(ValueError, match="rank"):
        BalancedPairSampler([index], num_replicas=2, rank=2)
    with pytest.raises(ValueError, match="balance"):
        BalancedPairSampler([index], balance="frames")
    with pytest.raises(ValueError, match="no sources"):
        BalancedPairSampler([])
    with pytest.raises(ValueError, match="drop_last"):
        BalancedPairSampler([index], num_samples=2, num_replicas=3, rank=0, drop_last=True)
    with pytest.raises(ValueError, match="epoch"):
        sampler.set_epoch(-1)


@pytest.mark.parametrize("world", [1, 2, 3, 7])
def test_sequential_sampler_covers_every_pair_once(world):
    tables = [skewed_table("x", 3, 40, 2, 20), EpisodeTable.from_lengths("y", 20, [30, 60, 10])]
    sources = [PairIndex(t, 0.8) for t in tables]
    total = len(enumerate_pairs(tables))
    shards = [list(SequentialPairSampler(sources, num_replicas=world, rank=r)) for r in range(world)]
    assert sorted(sum(shards, [])) == list(range(total))  # disjoint and covering, no padding
    assert sum(shards, []) == list(range(total))  # contiguous blocks in rank order
    assert max(map(len, shards)) - min(map(len, shards)) <= 1
    padded = [SequentialPairSampler(sources, num_replicas=world, rank=r, pad=True) for r in range(world)]
    assert len({len(p) for p in padded}) == 1
    assert set(sum((list(p) for p in padded), [])) == set(range(total))


def test_sequential_sampler_errors_and_decode():
    empty = PairIndex(EpisodeTable.from_lengths("empty", 20, [3]), 0.8)
    with pytest.raises(ValueError, match="no pairs"):
        SequentialPairSampler([empty])
    a = PairIndex(EpisodeTable.from_lengths("a", 20, [20]), 0.8)  # 4 pairs
    b = PairIndex(EpisodeTable.from_lengths("b", 20, [18]), 0.8)  # 2 pairs
    sampler = SequentialPairSampler([a, empty, b])
    src, pair = sampler.decode(list(sampler))
    assert src.tolist() == [0, 0, 0, 0, 2, 2] and pair.tolist() == [0, 1, 2, 3, 0, 1]
    with pytest.raises(IndexError):
        sampler.decode([6])


def test_sequential_sampler_fixed_shuffle_covers_every_pair_once_and_mixes_episodes():
    tables = [EpisodeTable.from_lengths("a", 20.0, [40] * 6), EpisodeTable.from_lengths("b", 20.0, [30] * 5)]
    srcs = [PairIndex(t, 0.8) for t in tables]
    total = sum(len(s) for s in srcs)
    shards = [SequentialPairSampler(srcs, num_replicas=2, rank=r, shuffle_seed=42) for r in range(2)]
    ids = np.concatenate([sh.indices() for sh in shards])
    assert sorted(ids.tolist()) == list(range(total))  # every pair exactly once across ranks
    again = SequentialPairSampler(srcs, num_replicas=2, rank=0, shuffle_seed=42).indices()
    np.testing.assert_array_equal(again, shards[0].indices())  # the same order every time
    # the first batch of 16 comes from many episodes (in id order it would be one episode's consecutive pairs)
    source, pair = shards[0].decode(shards[0].indices()[:16])
    episodes = {(int(s), int(srcs[s].decode(np.array([p]))[0][0])) for s, p in zip(source, pair)}
    assert len(episodes) >= 5
    plain = SequentialPairSampler(srcs, num_replicas=1, rank=0).indices()
    np.testing.assert_array_equal(plain, np.arange(total))
