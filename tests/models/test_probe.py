"""The motion probe (App. B): structure and parameter counts from eq. 20-21, standardisation, eq. 22 and metrics —
each against a hand computation or scipy (cached embeddings and balanced sampling: tests/eval/test_probe_cache.py;
the probe task's bookkeeping: tests/eval/test_probe_task.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch import nn

from gala_exp.models import methods
from gala_exp.models.probe.module import (
    FINGER_METRICS,
    FINGER_UNITS,
    MotionProbe,
    MotionProbeModule,
    StreamBranch,
    TargetNormalizer,
    entry_mask,
    finger_unit_codes,
    motion_error_sums,
    probe_loss,
    streams_for,
)

# App. B, written out: the streams of every method as (T_m, D_m).
APP_B_STREAMS = {
    "gala": [(4, 128)] * 3,                       # visual + the shared latent through both hand slots
    "gala_wo_pc": [(4, 128)],                     # visual only
    "opfa": [(4, 128)] + [(1, 1024)] * 4,         # w/o PC's visual + L/R x start/goal
    "metis": [(4, 128)] * 3,                      # visual + left + right
    "native_kinematics": [(4, 128)] * 3,
}


def expected_parameter_count(streams) -> int:
    """App. B by hand: per stream LN(D) 2D + Linear(T D, 256); state LN(21) + Linear(21, 128); the head."""
    branches = sum(2 * d + t * d * 256 + 256 for t, d in streams)
    state = 2 * 21 + 21 * 128 + 128
    d_in = 128 + 256 * len(streams)
    head = d_in * 256 + 256 + 256 * 18 + 18
    return branches + state + head


# ---------------------------------------------------------------------------------------------------- structure
@pytest.mark.parametrize("method", methods.names())
def test_parameter_count_and_layers_follow_app_b(method):
    shapes = streams_for(method)
    assert list(shapes.values()) == APP_B_STREAMS[method]
    probe = MotionProbe(shapes)
    assert sum(p.numel() for p in probe.parameters()) == expected_parameter_count(APP_B_STREAMS[method])
    for name, (t, d) in shapes.items():
        branch = probe.branches[name]
        assert branch.norm.normalized_shape == (d,)          # LN over the token width, before vec()
        assert (branch.proj.in_features, branch.proj.out_features) == (t * d, 256)
    ln, lin, act = probe.state_encoder
    assert isinstance(ln, nn.LayerNorm) and ln.normalized_shape == (21,)
    assert (lin.in_features, lin.out_features) == (21, 128) and isinstance(act, nn.GELU)
    l1, g, drop, l2 = probe.head
    assert (l1.in_features, l1.out_features) == (128 + 256 * len(shapes), 256)
    assert isinstance(g, nn.GELU) and isinstance(drop, nn.Dropout) and drop.p == 0.1
    assert (l2.in_features, l2.out_features) == (256, 18)


def test_gala_count_literal():
    # 3 x (256 + 512*256 + 256) + (42 + 2688 + 128) + (896*256 + 256) + (256*18 + 18)
    assert sum(p.numel() for p in MotionProbe(streams_for("gala")).parameters()) == 631_868


def _ln(x, w, b, eps=1e-5):
    mu = x.mean(-1, keepdim=True)
    var = ((x - mu) ** 2).mean(-1, keepdim=True)
    return (x - mu) / torch.sqrt(var + eps) * w + b


def _gelu(x):
    return 0.5 * x * (1.0 + torch.erf(x / math.sqrt(2.0)))


def test_forward_is_eq20_and_eq21_in_concatenation_order():
    torch.manual_seed(0)
    shapes = {"visual": (4, 8), "left": (2, 8), "right": (3, 5)}
    probe = MotionProbe(shapes, state_dim=21, branch_dim=16, state_hidden=8, head_hidden=12).eval()
    for p in probe.parameters():  # LN's affine parameters off their (1, 0) init so they matter
        nn.init.normal_(p, std=0.3)
    B = 5
    state = torch.randn(B, 21)
    streams = {k: torch.randn(B, t, d) for k, (t, d) in shapes.items()}

    def branch(x, m: StreamBranch):
        z = _ln(x, m.norm.weight, m.norm.bias).reshape(B, -1)  # LN per token, then vec()
        return _gelu(z @ m.proj.weight.T + m.proj.bias)

    ln, lin, _ = probe.state_encoder
    hs = _gelu(_ln(state, ln.weight, ln.bias) @ lin.weight.T + lin.bias)
    h = torch.cat([hs] + [branch(streams[k], probe.branches[k]) for k in ("visual", "left", "right")], -1)
    l1, _, _, l2 = probe.head
    expected = _gelu(h @ l1.weight.T + l1.bias) @ l2.weight.T + l2.bias
    torch.testing.assert_close(probe(state, streams), expected, rtol=1e-5, atol=1e-5)


def test_bad_inputs_are_named():
    probe = MotionProbe(streams_for("metis"))
    streams = {k: torch.zeros(2, *s) for k, s in streams_for("metis").items()}
    with pytest.raises(KeyError, match="right"):
        probe(torch.zeros(2, 21), {k: v for k, v in streams.items() if k != "right"})
    with pytest.raises(ValueError, match=r"\(B, 21\)"):
        probe(torch.zeros(2, 44), streams)
    with pytest.raises(ValueError, match="unknown probe method"):
        streams_for("lapa")


# ---------------------------------------------------------------------------------------------------- targets
def test_entry_mask_spreads_blocks_and_respects_dim_mask():
    mm = torch.tensor([[True, False, True], [False, False, True]])
    dm = torch.ones(2, 18, dtype=torch.bool)
    dm[1, 7:] = False  # a 1-d gripper: 11 padded finger dims
    m = entry_mask(mm, dm)
    assert m[0].tolist() == [True] * 3 + [False] * 3 + [True] * 12
    assert m[1].tolist() == [False] * 6 + [True] + [False] * 11


def test_standardisation_uses_valid_entries_only():
    y = torch.zeros(4, 18)
    y[:, 0] = torch.tensor([1.0, 3.0, 100.0, -50.0])    # rows 2, 3: invalid pos block (garbage)
    y[:, 6] = torch.tensor([2.0, 4.0, 9.0, 1000.0])     # row 3: that finger dim padded
    y[:, 7] = 5.0                                        # constant: std stays 1
    y[:, 3] = float("nan")                               # no valid rot entry anywhere (NaN must not leak)
    mm = torch.tensor([[True, False, True], [True, False, True], [False, False, True], [False, False, True]])
    dm = torch.ones(4, 18, dtype=torch.bool)
    dm[3, 6] = False
    norm = TargetNormalizer().fit(y, entry_mask(mm, dm))
    assert norm.mean[0].item() == pytest.approx(2.0) and norm.std[0].item() == pytest.approx(1.0)
    assert norm.mean[6].item() == pytest.approx(5.0)
    assert norm.std[6].item() == pytest.approx(math.sqrt((9 + 1 + 16) / 3))  # population std of 2, 4, 9
    assert norm.mean[7].item() == pytest.approx(5.0) and norm.std[7].item() == 1.0
    assert norm.mean[3].item() == 0.0 and norm.std[3].item() == 1.0 and norm.count[3].item() == 0
    assert norm.count[0].item() == 2 and norm.count[6].item() == 3
    z = torch.zeros(1, 18)
    z[0, 6] = 9.0
    torch.testing.assert_close(norm.denormalize(norm.normalize(z)), z)


def test_statistics_live_in_the_state_dict():
    module = MotionProbeModule(streams_for("gala_wo_pc"))
    y = torch.randn(10, 18) * 3 + 1
    module.fit_normalizer(y, torch.ones(10, 3, dtype=torch.bool), torch.ones(10, 18, dtype=torch.bool))
    fresh = MotionProbeModule(streams_for("gala_wo_pc"))
    fresh.load_state_dict(module.state_dict(), strict=True)
    torch.testing.assert_close(fresh.normalizer.mean, y.mean(0))
    torch.testing.assert_close(fresh.normalizer.std, y.std(0, unbiased=False))
    assert bool(fresh.normalizer.fitted)


# ---------------------------------------------------------------------------------------------------- eq. 22
def test_eq22_matches_a_hand_computation_with_masks():
    target = torch.zeros(2, 18)
    target[:, 3:6] = float("nan")  # the rot block is invalid everywhere: must add exactly 0, and no NaN
    pred = torch.zeros(2, 18, requires_grad=False)
    d = torch.zeros(2, 18)
    d[0, 0:3] = torch.tensor([0.5, -2.0, 0.0])   # smooth-L1 (beta 1): 0.125, 1.5, 0
    d[0, 6:8] = torch.tensor([1.0, 3.0])          # 0.5, 2.5
    d[0, 8] = 7.0                                 # padded dim: ignored
    d[1, 0:3] = torch.tensor([0.0, 0.0, 1.0])     # 0, 0, 0.5
    d[1, 6] = 0.2                                 # 0.02
    pred = (torch.nan_to_num(target) + d).requires_grad_(True)
    mm = torch.tensor([[True, False, True], [True, False, True]])
    dm = torch.zeros(2, 18, dtype=torch.bool)
    dm[:, 0:6] = True
    dm[0, 6:8] = True
    dm[1, 6] = True
    loss, terms = probe_loss(pred, target, entry_mask(mm, dm))
    expected_pos = (0.125 + 1.5 + 0.0 + 0.0 + 0.0 + 0.5) / 6
    expected_fin = (0.5 + 2.5 + 0.02) / 3
    assert terms["rot"].item() == 0.0
    assert terms["pos"].item() == pytest.approx(expected_pos)
    assert terms["finger"].item() == pytest.approx(expected_fin)
    assert loss.item() == pytest.approx(expected_pos + expected_fin)
    loss.backward()
    assert torch.isfinite(pred.grad).all()
    assert (pred.grad[:, 3:6] == 0).all() and pred.grad[0, 8] == 0


def test_empty_batch_blocks_give_zero_not_nan():
    loss, terms = probe_loss(torch.randn(3, 18), torch.randn(3, 18), torch.zeros(3, 18, dtype=torch.bool))
    assert loss.item() == 0.0 and all(v.item() == 0.0 for v in terms.values())


# ---------------------------------------------------------------------------------------------------- metrics
def _reference_errors(pred, target, mask):
    """Numpy + scipy: mean wrist-position norm, mean geodesic angle (deg), mean |finger error| over valid entries."""
    p, t, m = pred.numpy().astype(np.float64), target.numpy().astype(np.float64), mask.numpy()
    pos = [np.linalg.norm(p[i, :3] - t[i, :3]) for i in range(len(p)) if m[i, :3].all()]
    rot = [np.degrees((Rotation.from_rotvec(t[i, 3:6]).inv() * Rotation.from_rotvec(p[i, 3:6])).magnitude())
           for i in range(len(p)) if m[i, 3:6].all()]
    fin = np.abs(p[:, 6:] - t[:, 6:])[m[:, 6:]]
    return np.mean(pos), np.mean(rot), fin.mean(), len(pos), int(m[:, 6:].sum())


def test_physical_metrics_match_scipy():
    g = torch.Generator().manual_seed(3)
    pred, target = torch.randn(6, 18, generator=g), torch.randn(6, 18, generator=g)
    target[0, 3:6] = torch.tensor([0.0, 0.0, 3.0])  # near pi, where acos-based angles lose digits
    pred[0, 3:6] = torch.tensor([0.0, 0.0, -3.0])
    mm = torch.tensor([[1, 1, 1], [1, 1, 0], [0, 0, 1], [0, 0, 1], [1, 1, 1], [0, 0, 0]], dtype=torch.bool)
    dm = torch.ones(6, 18, dtype=torch.bool)
    dm[2, 7:] = False
    mask = entry_mask(mm, dm)
    rad = torch.zeros(6, 12, dtype=torch.int64)  # every slot revolute
    s = motion_error_sums(pred, target, mask, rad)
    pos, rot, fin, n_wrist, n_fin = _reference_errors(pred, target, mask)
    assert (s["pos_sum"] / s["pos_n"]).item() == pytest.approx(pos, rel=1e-9)
    assert (s["rot_sum"] / s["rot_n"]).item() == pytest.approx(rot, rel=1e-6)
    assert (s["finger_sum_rad"] / s["finger_n_rad"]).item() == pytest.approx(fin, rel=1e-9)
    assert s["pos_n"].item() == n_wrist == 3 and s["finger_n_rad"].item() == n_fin == 12 + 1 + 12 + 12
    assert s["finger_rows_rad"].item() == 4 and s["finger_n_opening"].item() == s["finger_n_m"].item() == 0
    with pytest.raises(ValueError, match="finger_units"):  # a finger error is never computed without units
        motion_error_sums(pred, target, mask)


@pytest.mark.filterwarnings("ignore:You are trying to `self.log")  # no Trainer here, on purpose
def test_module_test_metrics_are_de_standardised():
    """test_step on standardised predictions reports errors in metres / degrees / radians."""
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3, finger_units=[["rad"] * 12]).eval()
    g = torch.Generator().manual_seed(1)
    y = torch.randn(8, 18, generator=g) * torch.linspace(0.01, 2.0, 18) + torch.linspace(-1, 1, 18)
    mm = torch.ones(8, 3, dtype=torch.bool)
    mm[5:, :2] = False
    dm = torch.ones(8, 18, dtype=torch.bool)
    module.fit_normalizer(y, mm, dm)
    z = torch.randn(8, 18, generator=g)
    pred_phys = z * module.normalizer.std + module.normalizer.mean
    batch = {"state": torch.zeros(8, 3), "state_mask": torch.ones(8, 3, dtype=torch.bool),
             "streams": {"visual": torch.zeros(8, 1, 4)}, "motion_target": y, "motion_mask": mm,
             "motion_dim_mask": dm, "embodiment": torch.zeros(8, dtype=torch.int64)}
    for i, rows in enumerate((slice(0, 4), slice(4, 8))):  # two batches: the epoch sums must combine them
        module.probe.forward = lambda state, streams, rows=rows: z[rows]  # a fixed standardised prediction
        module.test_step({k: (v[rows] if k != "streams" else {"visual": v["visual"][rows]})
                          for k, v in batch.items()}, i)
    module.on_test_epoch_end()
    pos, rot, fin, n_wrist, _ = _reference_errors(pred_phys, y, entry_mask(mm, dm))
    r = module.test_results
    assert r["pos_err_m"] == pytest.approx(pos, rel=1e-5)
    assert r["rot_err_deg"] == pytest.approx(rot, rel=1e-4)
    assert r["finger_err_rad"] == pytest.approx(fin, rel=1e-5)
    assert r["n_test"] == 8 and r["n_test_wrist"] == n_wrist == 5
    assert r["n_test_finger_entries_rad"] == 8 * 12 and r["n_test_finger_samples_rad"] == 8
    assert "gripper_err_opening" not in r and "finger_err_m" not in r  # no such entry: absent, not NaN or 0
    assert r["n_test_finger_entries_opening"] == r["n_test_finger_entries_m"] == 0


def test_unfitted_normalizer_is_an_error():
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3)
    batch = {"state": torch.zeros(2, 3), "streams": {"visual": torch.zeros(2, 1, 4)},
             "motion_target": torch.zeros(2, 18), "motion_mask": torch.ones(2, 3, dtype=torch.bool)}
    with pytest.raises(RuntimeError, match="fit_normalizer"):
        module.training_step(batch, 0)


# ---------------------------------------------------------------------------------------------------- finger units
def test_finger_units_are_the_registrys():
    """The probe's unit list is the registry's (models import no embodiment code, so this test ties them)."""
    from gala_exp.embodiments.registry import NATIVE_UNITS

    assert FINGER_UNITS == NATIVE_UNITS and set(FINGER_METRICS) == set(FINGER_UNITS)
    assert FINGER_METRICS["rad"] == "finger_err_rad" and FINGER_METRICS["opening"] == "gripper_err_opening"
    with pytest.raises(ValueError, match="unknown unit"):
        finger_unit_codes([["deg"] * 12])
    with pytest.raises(ValueError, match="12 slot units"):
        finger_unit_codes([["rad"] * 11])


def test_finger_slot_units_follow_motion_target_layout():
    """For every registered embodiment, through :func:`motion_target` itself: each valid finger slot holds native
    dim ``j mod native_dim`` of a hand (so it has that dim's registry unit), and no valid slot is unit-less."""
    from gala_exp import embodiments
    from gala_exp.data.motion import finger_slot_units, motion_target

    for name in embodiments.vocabulary():
        emb = embodiments.get(name)
        units = finger_slot_units(emb.native_units, len(emb.sides))
        if emb.native_dim == 0:
            assert units == (None,) * 12, name
            continue
        # native dim k of hand h moves by 100 h + k, so each target slot names the dim it came from
        nd = emb.native_dim
        start = {s: torch.zeros(1, nd) for s in emb.sides}
        goal = {s: (100 * h + torch.arange(nd, dtype=torch.float32))[None] for h, s in enumerate(emb.sides)}
        if len(emb.sides) * nd <= 12:
            y, _, dm = motion_target(start, goal)
            for j in range(12):
                if dm[0, 6 + j]:
                    k = int(y[0, 6 + j]) % 100
                    assert units[j] == emb.native_units[k] and k == j % nd, (name, j)
            assert int(dm[0, 6:].sum()) == sum(u is not None for u in units), name
        pose = (torch.eye(3)[None], torch.zeros(1, 3))  # full pose: one hand's native vector
        side = emb.sides[-1]
        y, _, dm = motion_target({side: start[side]}, {side: goal[side]}, {side: pose}, {side: pose})
        assert all(units[j] == emb.native_units[int(y[0, 6 + j]) % 100] for j in range(12) if dm[0, 6 + j]), name


@pytest.mark.filterwarnings("ignore:You are trying to `self.log")  # no Trainer here, on purpose
def test_gripper_opening_error_never_enters_finger_err_rad():
    """one test batch with a Robotiq sample (its 1 finger slot an opening in [0, 1]) and a dexterous
    sample (inspire, 12 revolute slots). Units from the registry (``gala_exp.eval.probe.finger_units``, as the probe
    protocol builds them), ids from its vocabulary. ``finger_err_rad`` must equal a brute-force mean over the
    revolute entries only, and not move when the gripper's error grows 1000x; the opening error is its own metric."""
    from gala_exp import embodiments
    from gala_exp.eval.probe import finger_units

    vocab = embodiments.vocabulary()
    units = finger_units(vocab)
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3, finger_units=units).eval()
    ids = torch.tensor([vocab.index("robotiq_2f85"), vocab.index("inspire"), vocab.index("robotiq_2f85")])
    mm = torch.tensor([[False, False, True], [True, True, True], [False, False, True]])
    dm = torch.zeros(3, 18, dtype=torch.bool)
    dm[0, 6] = dm[2, 6] = True  # robotiq: slot 0 only
    dm[1, :] = True             # inspire full pose: wrist + 12 joints
    g = torch.Generator().manual_seed(0)
    y = torch.randn(3, 18, generator=g) * 0.1
    module.fit_normalizer(torch.randn(16, 18, generator=g), torch.ones(16, 3, dtype=torch.bool),
                          torch.ones(16, 18, dtype=torch.bool))

    def run(gripper_error: float) -> dict:
        pred = y.clone()
        pred[1, 6:] += torch.linspace(-0.3, 0.3, 12)  # the hand's joint errors (rad)
        pred[0, 6] += gripper_error
        pred[2, 6] -= 0.5 * gripper_error
        z = module.normalizer.normalize(pred)
        module.probe.forward = lambda state, streams: z
        module.test_step({"state": torch.zeros(3, 3), "streams": {"visual": torch.zeros(3, 1, 4)},
                          "motion_target": y, "motion_mask": mm, "motion_dim_mask": dm, "embodiment": ids}, 0)
        module.on_test_epoch_end()
        # brute force, per entry: the unit of slot j of sample i is the registry's, looked up by name
        pred_phys = module.normalizer.denormalize(z).double()
        by_unit: dict[str, list[float]] = {}
        for i in range(3):
            emb = embodiments.get(vocab[int(ids[i])])
            for j in range(12):
                if dm[i, 6 + j]:
                    unit = emb.native_units[j % emb.native_dim]
                    by_unit.setdefault(unit, []).append(abs(float(pred_phys[i, 6 + j] - y[i, 6 + j].double())))
        return {**module.test_results, "ref": {u: float(np.mean(v)) for u, v in by_unit.items()},
                "ref_n": {u: len(v) for u, v in by_unit.items()}}

    small, large = run(0.01), run(10.0)
    for r in (small, large):
        assert r["finger_err_rad"] == pytest.approx(r["ref"]["rad"], rel=1e-6)
        assert r["gripper_err_opening"] == pytest.approx(r["ref"]["opening"], rel=1e-6)
        assert r["n_test_finger_entries_rad"] == r["ref_n"]["rad"] == 12 and r["n_test_finger_samples_rad"] == 1
        assert r["n_test_finger_entries_opening"] == 2 and r["n_test_finger_samples_opening"] == 2
        assert "finger_err_m" not in r and r["n_test_finger_entries_m"] == 0
    assert large["finger_err_rad"] == pytest.approx(small["finger_err_rad"], rel=1e-9)
    assert large["finger_err_rad"] == pytest.approx(0.3 * 6 / 11, rel=1e-5)  # mean |linspace(-0.3, 0.3, 12)|
    assert large["gripper_err_opening"] == pytest.approx(7.5, rel=1e-5) and small["gripper_err_opening"] < 0.01


def test_a_split_without_wrist_entries_has_no_wrist_metrics():
    """Only gripper samples whose wrist block is invalid: no pos/rot error (absent, never NaN), the opening error
    and the counts still there."""
    from gala_exp import embodiments
    from gala_exp.eval.probe import finger_units

    vocab = embodiments.vocabulary()
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3, finger_units=finger_units(vocab)).eval()
    g = torch.Generator().manual_seed(0)
    module.fit_normalizer(torch.randn(16, 18, generator=g), torch.ones(16, 3, dtype=torch.bool),
                          torch.ones(16, 18, dtype=torch.bool))
    mm = torch.tensor([[False, False, True]] * 2)
    dm = torch.zeros(2, 18, dtype=torch.bool)
    dm[:, 6] = True
    y = torch.randn(2, 18, generator=g)
    module.probe.forward = lambda state, streams: module.normalizer.normalize(y + 0.25)
    module.test_step({"state": torch.zeros(2, 3), "streams": {"visual": torch.zeros(2, 1, 4)}, "motion_target": y,
                      "motion_mask": mm, "motion_dim_mask": dm,
                      "embodiment": torch.full((2,), vocab.index("robotiq_2f85"))}, 0)
    module.on_test_epoch_end()
    r = module.test_results
    assert "pos_err_m" not in r and "rot_err_deg" not in r and r["n_test_wrist"] == 0
    assert r["gripper_err_opening"] == pytest.approx(0.25, rel=1e-4) and r["n_test"] == 2
    assert all(np.isfinite(v) for v in r.values())


def test_finger_metrics_need_the_units_and_the_ids():
    """No unit is guessed: a module without finger_units, or a batch without embodiment ids, cannot score fingers."""
    batch = {"state": torch.zeros(1, 3), "streams": {"visual": torch.zeros(1, 1, 4)},
             "motion_target": torch.zeros(1, 18), "motion_mask": torch.tensor([[False, False, True]]),
             "motion_dim_mask": torch.ones(1, 18, dtype=torch.bool)}
    for units, b, err in ((None, {**batch, "embodiment": torch.zeros(1, dtype=torch.int64)}, ValueError),
                          ([["rad"] * 12], batch, KeyError),
                          ([["rad"] * 12], {**batch, "embodiment": torch.ones(1, dtype=torch.int64)}, ValueError),
                          ([["opening"] + [None] * 11], {**batch, "embodiment": torch.zeros(1, dtype=torch.int64)},
                           ValueError)):  # 12 valid slots, 1 with a unit: targets and registry disagree
        module = MotionProbeModule({"visual": (1, 4)}, state_dim=3, finger_units=units)
        module.fit_normalizer(torch.zeros(1, 18), torch.ones(1, 3, dtype=torch.bool), None)
        with pytest.raises(err):
            module.test_step(b, 0)


@pytest.mark.parametrize("seed", range(3))
def test_the_constant_baselines_are_the_training_mean_and_no_motion_scored_like_the_probe(seed):
    """``eval.probe.constant_baselines`` against a brute-force loop: the mean of each dimension over its valid
    training entries, and zeros, scored on the test rows — wrist error as a norm, rotation as scipy's angle between
    the rotation vectors, the finger block per unit (inspire: rad; robotiq: its one opening slot)."""

    from gala_exp import embodiments
    from gala_exp.eval.probe import constant_baselines

    vocab = embodiments.vocabulary()
    g = torch.Generator().manual_seed(seed)

    def split(n):
        y = torch.randn(n, 18, generator=g, dtype=torch.float64) * 0.2
        emb = torch.randint(0, 2, (n,), generator=g)  # 0 inspire (everything), 1 robotiq (slot 6 only)
        dm = torch.zeros(n, 18, dtype=torch.bool)
        dm[emb == 0] = True
        dm[emb == 1, 6] = True
        mm = torch.stack([dm[:, 0:3].any(1), dm[:, 3:6].any(1), dm[:, 6:].any(1)], 1)
        ids = torch.where(emb == 0, vocab.index("inspire"), vocab.index("robotiq_2f85"))
        return {"motion_target": y.float(), "motion_mask": mm, "motion_dim_mask": dm}, ids

    train, _ = split(40)
    test, ids = split(30)
    got = constant_baselines(train, test, ids, vocab)
    yt, mt = train["motion_target"].double().numpy(), train["motion_dim_mask"].numpy()
    mean = np.array([yt[mt[:, d], d].mean() for d in range(18)])
    y, m = test["motion_target"].double().numpy(), test["motion_dim_mask"].numpy()
    full = m[:, 0]
    for name, pred in (("mean", mean), ("zero", np.zeros(18))):
        pos = np.mean([np.linalg.norm(pred[:3] - r[:3]) for r in y[full]])
        rot = np.mean([np.degrees((Rotation.from_rotvec(pred[3:6]).inv() * Rotation.from_rotvec(r[3:6])).magnitude())
                       for r in y[full]])
        rad = np.mean(np.abs(pred[6:] - y[full, 6:]))
        opening = np.mean(np.abs(pred[6] - y[~full, 6]))
        assert got[f"baseline_{name}_pos_err_m"] == pytest.approx(pos, rel=1e-5)
        assert got[f"baseline_{name}_rot_err_deg"] == pytest.approx(rot, rel=1e-4)
        assert got[f"baseline_{name}_finger_err_rad"] == pytest.approx(rad, rel=1e-5)
        assert got[f"baseline_{name}_gripper_err_opening"] == pytest.approx(opening, rel=1e-5)
    assert "baseline_mean_finger_err_m" not in got  # no entry of that unit: absent, not 0 or NaN
