"""Negative controls for the motion probe: App. B's probe, trained and tested by the project's own protocol
(:func:`gala_exp.eval.probe.fit_probe`: the ``experiment=probe`` config's network, AdamW, balanced sampling, early
stopping on ``val/loss``, best checkpoint, test metrics) on synthetic cached embeddings this test makes.

Data: rows of two embodiments of the registry, inspire (full pose: wrist + 12 revolute finger slots) and robotiq
(one gripper-opening slot). The 18-d target is ``scale * (0.5 * state @ A + z)``: a part the 21-d state predicts and
a part ``z ~ N(0, 1)`` it cannot. Three probes on the same rows:

- state only: no latent stream (the App. B network with no branch; there is no such row in the paper's table, it is
  the baseline a latent must beat);
- encoding latent: one (4, 32) stream, a fixed random affine map of the target's unpredictable part ``z`` plus
  noise (std 0.05 against signal std ~1). Affine, not linear: the branch's LayerNorm is invariant to scaling each
  token, so a purely linear map would hide the size of ``z``;
- random latent: the same map applied to an independent draw ``z'`` (same distribution, no information).

The probe must use an informative latent (error well below the state-only probe's) and must not be helped by an
uninformative one (error within the seed spread of the state-only probe's). Errors: ``finger_err_rad`` (revolute
slots only) and ``pos_err_m``. The state-only probe is near the best any probe without the latent can do: the
floor is the unpredictable part's mean absolute error, 0.3 sqrt(2/pi) = 0.2394 rad and 0.05 E[chi_3] = 0.0798 m.

Measured (seeds 0-4, one thread, 20 epochs; ATEN_CPU_CAPABILITY=default and =avx2 agree to 7 significant digits,
e.g. seed 2 state-only finger 0.24363209796 vs 0.24363209815; the CPU has no AVX-512, so avx2 is also the unset
default)::

    seed | finger_err_rad (rad)                     | pos_err_m (m)
         | state   enc     rnd     enc/st  rnd/st-1 | state   enc     rnd     enc/st  rnd/st-1
    0    | 0.2488  0.0641  0.2542  0.258   +0.022   | 0.0823  0.0198  0.0840  0.241   +0.022
    1    | 0.2502  0.0659  0.2553  0.263   +0.020   | 0.0838  0.0200  0.0852  0.238   +0.017
    2    | 0.2436  0.0654  0.2562  0.269   +0.052   | 0.0820  0.0195  0.0835  0.238   +0.019
    3    | 0.2525  0.0648  0.2574  0.257   +0.020   | 0.0852  0.0200  0.0863  0.235   +0.013
    4    | 0.2440  0.0641  0.2482  0.263   +0.017   | 0.0835  0.0201  0.0848  0.241   +0.015

Bounds and their margins: (a) enc/state < 0.5 (worst 0.269: 1.9x inside). (b) -0.02 < rnd/state - 1 < 0.10: a
random latent never helped (smallest gap +0.013, 0.033 above the lower bound) and cost 1.3-5.2% (a 128-d noise input
the probe partly fits before early stopping; 1.9x inside the upper bound). Over the 5 seeds the state-only error's
sample std is 0.0039 rad / 0.0013 m and the mean random-minus-state gap 0.0064 rad (1.6 std) / 0.0014 m (1.1 std),
against the slow test's k = 3. State-only / floor: 1.018-1.054 (finger), 1.027-1.068 (pos), against 1.15.
"""

from __future__ import annotations

import math
import statistics

import pytest
import torch

from gala_testing import record_margin
pytestmark = [pytest.mark.usefixtures("one_thread"),
              pytest.mark.filterwarnings("ignore::UserWarning"),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

N = {"train": 1024, "val": 256, "test": 512}
TOKENS, WIDTH = 4, 32
EPISODE = 16          # rows per synthetic episode (the balanced sampler's unit)
MAX_EPOCHS = 20       # App. B: <= 100; a cap that keeps the default suite short (see the measured margins)
SCALE = torch.tensor([0.05] * 3 + [0.2] * 3 + [0.3] * 12)  # m | rad (rotation vector) | rad or opening


def _split(split: str, kind: str, seed: int) -> dict:
    """One split's rows as the embedding cache holds them, for latent ``kind`` in none | encoding | random.

    The state map A and the latent map (W, b) are fixed (data seed 0) for every split and kind; the rows are
    drawn from ``seed`` and the split, identically for every kind (only the latent differs)."""
    from gala_exp import embodiments
    from gala_exp.eval.probe_cache import CachedEmbeddings

    fixed = torch.Generator().manual_seed(0)
    A = torch.randn(21, 18, generator=fixed) / math.sqrt(21)
    W = torch.randn(18, TOKENS * WIDTH, generator=fixed) / math.sqrt(18)
    b = torch.randn(TOKENS * WIDTH, generator=fixed)
    n = N[split]
    g = torch.Generator().manual_seed(1000 * seed + list(N).index(split))
    state = torch.randn(n, 21, generator=g)
    z = torch.randn(n, 18, generator=g)
    y = SCALE * (0.5 * state @ A + z)
    vocab = embodiments.vocabulary()
    gripper = torch.arange(n) % 4 == 3  # a quarter robotiq rows: finger slot 0 only, no wrist
    emb = torch.where(gripper, vocab.index("robotiq_2f85"), vocab.index("inspire"))
    dim_mask = torch.ones(n, 18, dtype=torch.bool)
    dim_mask[gripper] = False
    dim_mask[gripper, 6] = True
    motion_mask = torch.stack([dim_mask[:, 0:3].any(1), dim_mask[:, 3:6].any(1), dim_mask[:, 6:].any(1)], 1)
    y = torch.where(dim_mask, y, torch.zeros_like(y))
    source = {"none": None, "encoding": z, "random": torch.randn(n, 18, generator=g)}[kind]
    streams = {}
    if source is not None:
        lat = torch.where(dim_mask, source, torch.zeros_like(source)) @ W + b
        streams["latent"] = (lat + 0.05 * torch.randn(lat.shape, generator=g)).reshape(n, TOKENS, WIDTH)
    episode = torch.arange(n) // EPISODE
    cache = {"targets": {"state": state, "state_mask": torch.ones(n, 21, dtype=torch.bool), "motion_target": y,
                         "motion_mask": motion_mask, "motion_dim_mask": dim_mask},
             "ids": {"dataset": torch.zeros(n, dtype=torch.int64), "episode": episode, "frame": torch.arange(n),
                     "task": episode % 3, "embodiment": emb.to(torch.int64)}}
    return CachedEmbeddings(streams, cache)


def _probe(kind: str, seed: int, tmp_path) -> dict:
    """Train + test the probe by the project's protocol (experiment=probe's config) on one latent kind."""
    from gala_exp.eval.probe import fit_probe
    from gala_testing import compose_config

    cfg = compose_config(["experiment=probe", "logger=none", f"seed={seed}", f"probe.max_epochs={MAX_EPOCHS}",
                          "trainer.enable_progress_bar=false", "+trainer.enable_model_summary=false"],
                         tmp_path=tmp_path / f"{kind}_{seed}")
    datasets = {s: _split(s, kind, seed) for s in N}
    metrics, best = fit_probe(cfg, datasets, method=None)
    assert best is not None and metrics["epochs"] <= MAX_EPOCHS
    return metrics


def measure(seed: int, tmp_path) -> dict[str, dict]:
    return {kind: _probe(kind, seed, tmp_path) for kind in ("none", "encoding", "random")}


#: The state-only probe's floor: the mean absolute error of the target's unpredictable part (module docstring).
FLOOR = {"finger_err_rad": 0.3 * math.sqrt(2 / math.pi), "pos_err_m": 0.05 * 2 * math.sqrt(2 / math.pi)}
ENC_RATIO = 0.5                 # (a) err_encoding < 0.5 err_state
RANDOM_REL = (-0.02, 0.10)      # (b) err_random / err_state - 1 inside this
K_STD = 3.0                     # (b, slow) |mean over seeds of err_random - err_state| < 3 std over seeds of err_state


def _assert_controls(runs: dict[str, dict], record=None) -> None:
    """(a) and (b) on one seed's three probes; bounds and measured margins in the module docstring."""
    state, enc, rnd = runs["none"], runs["encoding"], runs["random"]
    for m in ("finger_err_rad", "pos_err_m"):
        record_margin(record, f"{m}: encoding / state", enc[m] / state[m], ENC_RATIO)
        record_margin(record, f"{m}: random / state", rnd[m] / state[m], 1.0 + RANDOM_REL[1])
        record_margin(record, f"{m}: random / state (lower)", rnd[m] / state[m], 1.0 + RANDOM_REL[0], below=False)
        assert state[m] < 1.15 * FLOOR[m], (m, state[m], FLOOR[m])  # the baseline is a trained probe
        assert enc[m] < ENC_RATIO * state[m], (m, enc[m], state[m])
        assert RANDOM_REL[0] < rnd[m] / state[m] - 1.0 < RANDOM_REL[1], (m, rnd[m], state[m])
    # the per-unit bookkeeping on the way: 384 inspire rows x 12 revolute slots, 128 robotiq openings
    assert state["n_test_finger_entries_rad"] == 12 * 384 and state["n_test_finger_entries_opening"] == 128
    assert "gripper_err_opening" in state and "finger_err_m" not in state


def test_probe_uses_an_encoding_latent_and_ignores_a_random_one(tmp_path, record_property):
    """Seed 0: three probes of 20 epochs (17 s measured on a shared 2-core machine at load average ~5)."""
    _assert_controls(measure(0, tmp_path), record=record_property)


@pytest.mark.slow
def test_probe_controls_hold_over_seeds(tmp_path, record_property):
    """Seeds 0-4: each passes (a) and (b), and the random latent's mean gap to the state-only probe is inside k = 3
    standard deviations (over the seeds) of the state-only error. Run it once per kernel, e.g.
    ``ATEN_CPU_CAPABILITY=default python -m pytest -m slow tests/eval/test_probe_controls.py``."""
    runs = {seed: measure(seed, tmp_path) for seed in range(5)}
    for r in runs.values():
        _assert_controls(r, record=record_property)
    for m in ("finger_err_rad", "pos_err_m"):
        state = [runs[s]["none"][m] for s in runs]
        gaps = [runs[s]["random"][m] - runs[s]["none"][m] for s in runs]
        assert abs(statistics.fmean(gaps)) < K_STD * statistics.stdev(state), (m, gaps, state)
