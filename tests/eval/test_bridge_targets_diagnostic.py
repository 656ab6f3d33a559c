"""scripts/diagnostics/bridge_targets.py's measurements on code tables whose answers are known by construction."""

from __future__ import annotations

import importlib.util

import numpy as np

from gala_testing import REPO

_spec = importlib.util.spec_from_file_location("bridge_targets", REPO / "scripts" / "diagnostics" / "bridge_targets.py")
bt = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bt)


def _table(episodes: int = 8, length: int = 80, stride: int = 2):
    keys = np.array([(s, e, f) for s in (0, 1) for e in range(episodes) for f in range(0, length, stride)])
    return keys, keys[:, 2] / length


def test_codes_set_by_the_phase_are_predicted_exactly_and_beat_the_majority():
    keys, phase = _table()
    codes = np.repeat(np.minimum((phase * 4).astype(int), 3)[:, None], 8, axis=1)  # 4 phase quarters, 4 codes
    acc, maj = bt.phase_predictability(keys, codes)
    assert acc == 1.0 and maj == 0.25  # each quarter's code is a quarter of the held-out pairs


def test_codes_independent_of_the_phase_gain_nothing_from_it():
    keys, _ = _table(episodes=40)
    codes = np.where(keys[:, 1:2] % 2 == 0, 0, 1).repeat(8, axis=1)  # the code is the episode's parity, not its phase
    acc, maj = bt.phase_predictability(keys, codes)
    assert acc == maj  # any phase bin's majority is the source's


def test_smoothness_counts_the_pairs_two_frames_later_and_ignores_absent_codes():
    keys, _ = _table(episodes=1, length=16)  # frames 0, 2, ..., 14 of one episode per source
    codes = np.zeros((len(keys), 8), dtype=np.int64)
    codes[:, :4] = (keys[:, 2] // 4)[:, None]  # visual: changes every second pair -> f, f+2 agree for f % 4 == 0
    codes[:, 4:] = -1  # geometric absent except in the first token of the first two pairs, which agree
    codes[:2, 4] = 5
    got = bt.smoothness(keys, codes)
    assert got["visual"] == 4 / 7  # of the 7 (f, f+2) pairs per episode, f in {0, 4, 8, 12} agree
    assert got["geometric"] == 1.0
