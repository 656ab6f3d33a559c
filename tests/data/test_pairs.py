"""PairIndex and EpisodeTable against brute-force enumeration in plain Python."""

import logging

import numpy as np
import pytest

from gala_exp.data.episodes import EpisodeTable
from gala_exp.data.pairs import Pair, PairIndex, goal_offset_steps


def brute_force_pairs(ids, lengths, k, stride=1, keep=None):
    """Every (episode, t, t+k) with t a multiple of stride and t+k inside the episode, ordered by id then t."""
    out = []
    for ep, length in sorted(zip(ids, lengths)):
        if keep is not None and ep not in keep:
            continue
        t = 0
        while t + k <= length - 1:
            out.append((ep, t, t + k))
            t += stride
    return out


@pytest.mark.parametrize(
    "offset, fps, k",
    [(0.8, 20, 16), (0.8, 15, 12), (0.8, 30, 24), (0.8, 10, 8), (0.25, 10, 3),  # 2.5 rounds up
     (0.35, 10, 4), (0.01, 20, 1), (0.8, 29.97, 24), (1.0, 1, 1)],
)
def test_goal_offset_steps(offset, fps, k):
    assert goal_offset_steps(offset, fps) == k


@pytest.mark.parametrize("offset, fps", [(0.0, 20), (-0.8, 20), (float("nan"), 20), (0.8, 0), (0.8, -5),
                                         (0.8, float("inf"))])
def test_goal_offset_steps_rejects(offset, fps):
    with pytest.raises(ValueError):
        goal_offset_steps(offset, fps)


def test_matches_brute_force_with_shuffled_rows_and_stride():
    rng = np.random.default_rng(0)
    ids = rng.permutation(np.arange(0, 200, 3))  # non-contiguous, unordered ids
    lengths = rng.integers(0, 60, size=ids.shape[0])
    table = EpisodeTable.from_lengths("src", 20, lengths, episode_index=ids)
    for stride in (1, 3):
        index = PairIndex(table, 0.8, stride=stride)
        expected = brute_force_pairs(ids.tolist(), lengths.tolist(), 16, stride)
        assert index.k == 16
        assert len(index) == len(expected)
        assert [tuple(r) for r in index.as_arrays().tolist()] == expected
        # Scalar access, including negative indices, agrees with the vectorised path.
        assert index[0] == Pair(*expected[0])
        assert index[-1] == Pair(*expected[-1])
        assert index[len(index) // 2] == Pair(*expected[len(index) // 2])
        # Per-episode views.
        for ep in ids.tolist():
            mine = [(int(a), int(b)) for a, b in index.pairs_of_episode(ep)]
            assert mine == [(t, g) for e, t, g in expected if e == ep]
            got = index.decode(index.pair_ids_of_episode(ep))
            assert np.all(got[0] == ep) and got[1].tolist() == [t for t, _ in mine]
        short = sorted(e for e, n in zip(ids.tolist(), lengths.tolist()) if n < 17)
        assert index.dropped_episodes.tolist() == short
        assert index.num_dropped_frames == sum(n for n in lengths.tolist() if n < 17)
        assert index.num_episodes + len(short) == len(ids)


def test_pairs_never_cross_episodes():
    table = EpisodeTable.from_lengths("src", 20, [17, 18, 40, 16, 100])
    index = PairIndex(table, 0.8)
    ep, start, goal = index.decode(np.arange(len(index)))
    lengths = np.array([17, 18, 40, 16, 100])
    assert np.all(goal - start == 16)
    assert np.all(start >= 0) and np.all(goal <= lengths[ep] - 1)
    # Exactly-boundary episode: length k+1 gives one pair, length k none.
    assert index.pairs_of_episode(0).tolist() == [[0, 16]]
    assert index.pairs_of_episode(3).shape == (0, 2)
    assert index.dropped_episodes.tolist() == [3]


def test_fps_sets_k():
    index = PairIndex(EpisodeTable.from_lengths("slow", 10, [30]), 0.8)
    assert index.k == 8 and len(index) == 30 - 8


def test_episode_subset_and_errors():
    table = EpisodeTable.from_lengths("src", 20, [40, 40, 40, 5], episode_index=[10, 11, 12, 13])
    index = PairIndex(table, 0.8, episodes=[12, 10, 13])
    assert index.episodes.tolist() == [10, 12]
    assert index.dropped_episodes.tolist() == [13]
    assert len(index) == 2 * (40 - 16)
    with pytest.raises(KeyError, match="11"):
        index.pairs_of_episode(11)  # in the table, not in the subset
    with pytest.raises(KeyError, match="99"):
        PairIndex(table, 0.8, episodes=[10, 99])
    with pytest.raises(ValueError, match="repeated"):
        PairIndex(table, 0.8, episodes=[10, 10])
    with pytest.raises(ValueError, match="goal_offset_s"):
        PairIndex(table, 0.0)
    with pytest.raises(ValueError, match="stride"):
        PairIndex(table, 0.8, stride=0)
    with pytest.raises(IndexError):
        index[len(index)]
    with pytest.raises(IndexError):
        index.decode([-1])
    with pytest.raises(TypeError):
        index[1.0]


def test_dropped_episodes_are_logged(caplog):
    with caplog.at_level(logging.WARNING, logger="gala_exp.data.pairs"):
        PairIndex(EpisodeTable.from_lengths("tiny", 20, [3, 40]), 0.8)
    assert "tiny" in caplog.text and "1 of 2" in caplog.text


def test_episode_table_validation():
    with pytest.raises(ValueError, match="fps"):
        EpisodeTable.from_lengths("a", 0, [3])
    with pytest.raises(ValueError, match="fps"):
        EpisodeTable.from_lengths("a", -20, [3])
    with pytest.raises(ValueError, match="duplicate"):
        EpisodeTable.from_lengths("a", 20, [3, 4], episode_index=[1, 1])
    with pytest.raises(ValueError, match="length"):
        EpisodeTable.from_lengths("a", 20, [3, -4])
    with pytest.raises(ValueError, match="task_index"):
        EpisodeTable.from_lengths("a", 20, [3, 4], task_index=[0])
    with pytest.raises(ValueError, match="integers"):
        EpisodeTable.from_lengths("a", 20, [3.5])
    with pytest.raises(ValueError, match="no name"):
        EpisodeTable.from_lengths("a", 20, [3, 4], task_index=[0, 2], task_names=["x", "y"])
    table = EpisodeTable.from_lengths("a", 20, [3, 4])
    with pytest.raises(ValueError):
        table.length[0] = 7  # read-only: the table is frozen all the way down


def test_from_task_lists_takes_the_first_task():
    # GR00T's RoboCasa-GR1 layout: instruction first, then a "valid" annotation (tests/artifacts/reference).
    vocab = ["pick the squash", "valid", "pick the ketchup"]
    table = EpisodeTable.from_task_lists(
        "gr1", 20, [416, 470, 470], [["pick the squash", "valid"], ["pick the ketchup", "valid"], "pick the squash"],
        task_vocab=vocab,
    )
    assert table.task_index.tolist() == [0, 2, 0]
    assert table.task_names == tuple(vocab)
    auto = EpisodeTable.from_task_lists("x", 20, [5, 5, 5], ["b", "a", "b"])
    assert auto.task_index.tolist() == [0, 1, 0] and auto.task_names == ("b", "a")
    with pytest.raises(KeyError, match="nope"):
        EpisodeTable.from_task_lists("x", 20, [5], [["nope"]], task_vocab=vocab)
    with pytest.raises(ValueError, match="no task"):
        EpisodeTable.from_task_lists("x", 20, [5], [[]])
