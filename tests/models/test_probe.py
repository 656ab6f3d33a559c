"""The motion probe (App. B): structure and parameter counts from eq. 20-21, standardisation, eq. 22, metrics,
cached embeddings, balanced sampling and the probe task's bookkeeping — each against a hand computation or scipy."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from torch import nn

from gala_exp.models.probe.embeddings import (
    BalancedRowSampler,
    CachedEmbeddings,
    assemble_streams,
    compute_embeddings,
    config_digest,
    load_or_compute,
    match_rows,
    model_digest,
)
from gala_exp.models.probe.module import (
    METHODS,
    MotionProbe,
    MotionProbeModule,
    StreamBranch,
    TargetNormalizer,
    entry_mask,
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
@pytest.mark.parametrize("method", METHODS)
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
    s = motion_error_sums(pred, target, mask)
    pos, rot, fin, n_wrist, n_fin = _reference_errors(pred, target, mask)
    assert (s["pos_sum"] / s["pos_n"]).item() == pytest.approx(pos, rel=1e-9)
    assert (s["rot_sum"] / s["rot_n"]).item() == pytest.approx(rot, rel=1e-6)
    assert (s["finger_sum"] / s["finger_n"]).item() == pytest.approx(fin, rel=1e-9)
    assert s["pos_n"].item() == n_wrist == 3 and s["finger_n"].item() == n_fin == 12 + 1 + 12 + 12


@pytest.mark.filterwarnings("ignore:You are trying to `self.log")  # no Trainer here, on purpose
def test_module_test_metrics_are_de_standardised():
    """test_step on standardised predictions reports errors in metres / degrees / radians."""
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3).eval()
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
             "motion_dim_mask": dm}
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


def test_unfitted_normalizer_is_an_error():
    module = MotionProbeModule({"visual": (1, 4)}, state_dim=3)
    batch = {"state": torch.zeros(2, 3), "streams": {"visual": torch.zeros(2, 1, 4)},
             "motion_target": torch.zeros(2, 18), "motion_mask": torch.ones(2, 3, dtype=torch.bool)}
    with pytest.raises(RuntimeError, match="fit_normalizer"):
        module.training_step(batch, 0)


# ---------------------------------------------------------------------------------------------------- streams
def _cache(n, latents, frames=None):
    ids = {"dataset": torch.zeros(n, dtype=torch.long), "episode": torch.arange(n) // 2,
           "frame": torch.as_tensor(frames if frames is not None else list(range(n))),
           "task": torch.zeros(n, dtype=torch.long), "embodiment": torch.zeros(n, dtype=torch.long)}
    targets = {"state": torch.randn(n, 21), "state_mask": torch.ones(n, 21, dtype=torch.bool),
               "motion_target": torch.randn(n, 18), "motion_mask": torch.ones(n, 3, dtype=torch.bool),
               "motion_dim_mask": torch.ones(n, 18, dtype=torch.bool)}
    return {"latents": latents, "ids": ids, "targets": targets}


def test_gala_feeds_its_shared_latent_through_both_hand_slots():
    geo = torch.randn(3, 4, 128)
    lat = {"visual": torch.randn(3, 4, 128), "visual_mask": torch.ones(3, dtype=torch.bool),
           "geometric": geo, "geometric_mask": torch.tensor([True, False, True])}
    s = assemble_streams("gala", _cache(3, lat))
    assert list(s) == list(streams_for("gala"))
    assert s["left"] is s["right"]
    torch.testing.assert_close(s["left"][[0, 2]], geo[[0, 2]])
    assert (s["left"][1] == 0).all()  # invalid latent zero-filled
    wo = assemble_streams("gala_wo_pc", _cache(3, {"visual": lat["visual"]}))
    assert list(wo) == ["visual"]
    with pytest.raises(KeyError, match="left"):  # a GALA cache given for METIS
        assemble_streams("metis", _cache(3, lat))


def test_opfa_pairs_wo_pc_visual_by_sample_id():
    g = torch.randn(4, 2, 2, 1024)
    gm = torch.ones(4, 2, 2, dtype=torch.bool)
    gm[1, 1, 0] = False  # goal, left missing
    opfa = _cache(4, {"geometric": g, "geometric_mask": gm}, frames=[0, 1, 2, 3])
    vis = torch.randn(4, 4, 128)
    order = [2, 0, 3, 1]  # the partner cache lists the same samples in another order
    partner = _cache(4, {"visual": vis[order]}, frames=[0, 1, 2, 3])
    partner["ids"] = {k: v[order] for k, v in opfa["ids"].items()}
    s = assemble_streams("opfa", opfa, partner)
    assert list(s) == ["visual", "left_start", "right_start", "left_goal", "right_goal"]
    torch.testing.assert_close(s["visual"], vis)
    torch.testing.assert_close(s["right_goal"][:, 0], g[:, 1, 1])
    torch.testing.assert_close(s["left_start"][:, 0], g[:, 0, 0])
    assert (s["left_goal"][1] == 0).all() and s["left_goal"].shape == (4, 1, 1024)
    partner["ids"]["frame"] = partner["ids"]["frame"] + 10  # no sample matches any more
    with pytest.raises(KeyError, match="no match"):
        assemble_streams("opfa", opfa, partner)
    with pytest.raises(ValueError, match="visual_cache"):
        assemble_streams("opfa", opfa)


def test_match_rows_rejects_ambiguous_partner():
    ids = {"dataset": torch.tensor([0, 0]), "episode": torch.tensor([1, 1]), "frame": torch.tensor([5, 5])}
    with pytest.raises(ValueError, match="twice"):
        match_rows({k: v[:1] for k, v in ids.items()}, ids)


def test_cached_embeddings_batches_by_one_gather():
    lat = {"visual": torch.randn(5, 4, 128)}
    cache = _cache(5, lat)
    ds = CachedEmbeddings(assemble_streams("gala_wo_pc", cache), cache)
    batches = list(ds.loader(2))
    assert [b["state"].shape[0] for b in batches] == [2, 2, 1]
    torch.testing.assert_close(batches[1]["streams"]["visual"], lat["visual"][2:4])
    assert batches[0]["motion_mask"].dtype == torch.bool and batches[2]["frame"].tolist() == [4]


# ---------------------------------------------------------------------------------------------------- sampling
def test_balanced_row_weights_closed_form():
    # task 0: episode A (2 rows), B (1 row); task 1: episode C (3 rows); all in dataset 0
    dataset = torch.zeros(6, dtype=torch.long)
    task = torch.tensor([0, 0, 0, 1, 1, 1])
    episode = torch.tensor([7, 7, 8, 9, 9, 9])
    s = BalancedRowSampler(dataset, task, episode, num_samples=200_000, seed=0)
    expected = np.array([1 / 8, 1 / 8, 1 / 4, 1 / 6, 1 / 6, 1 / 6])
    np.testing.assert_allclose(s.weights, expected)
    freq = np.bincount(np.fromiter(iter(s), dtype=np.int64), minlength=6) / 200_000
    np.testing.assert_allclose(freq, expected, atol=0.005)
    s.set_epoch(0)
    a = list(s)
    s.set_epoch(1)
    assert a == list(BalancedRowSampler(dataset, task, episode, num_samples=200_000, seed=0)) and a != list(s)


def test_same_task_id_in_two_datasets_is_two_tasks():
    s = BalancedRowSampler(torch.tensor([0, 1, 1]), torch.tensor([0, 0, 0]), torch.tensor([0, 0, 1]))
    np.testing.assert_allclose(s.weights, [1 / 2, 1 / 4, 1 / 4])


# ---------------------------------------------------------------------------------------------------- cache
class _FakeEncoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.ones(1))
        self.calls = 0

    def encode(self, batch):
        self.calls += 1
        B = batch["state"].shape[0]
        v = batch["state"][:, :1, None].expand(B, 4, 8) * self.w
        return {"visual": v, "visual_indices": torch.zeros(B, 4, dtype=torch.long),
                "visual_mask": torch.ones(B, dtype=torch.bool)}


def _batches(n_batches=2, B=3):
    out = []
    for b in range(n_batches):
        c = _cache(B, {}, frames=list(range(b * B, (b + 1) * B)))
        out.append({**c["ids"], **c["targets"], "language": ["x"] * B})
    return out


def test_compute_and_cache_round_trip(tmp_path):
    enc, batches = _FakeEncoder(), _batches()
    out = compute_embeddings(enc, batches, device="cpu", prepare=lambda b: {**b, "prepared": True})
    assert set(out["latents"]) == {"visual", "visual_mask"}  # code indices are not cached
    assert out["latents"]["visual"].shape == (6, 4, 8) and out["ids"]["frame"].tolist() == list(range(6))
    torch.testing.assert_close(out["latents"]["visual"][:, 0, 0],
                               torch.cat([b["state"][:, 0] for b in batches]))
    path = tmp_path / "c" / "train-x.pt"
    calls = []

    def compute():
        calls.append(1)
        return compute_embeddings(enc, batches, device="cpu")

    meta = {"split": "train", "model": model_digest(enc), "data": "d"}
    first = load_or_compute(path, compute, meta=meta)
    again = load_or_compute(path, compute, meta=meta)
    assert len(calls) == 1 and path.exists() and not list(path.parent.glob("*.tmp"))
    torch.testing.assert_close(again["latents"]["visual"], first["latents"]["visual"])
    load_or_compute(path, compute, meta={**meta, "data": "other"})  # other key content: recomputed
    assert len(calls) == 2


def test_digests_see_weights_and_config_not_loader_settings():
    a, b = _FakeEncoder(), _FakeEncoder()
    assert model_digest(a) == model_digest(b)
    with torch.no_grad():
        b.w.add_(1e-3)
    assert model_digest(a) != model_digest(b)
    base = {"stage": "probe", "num_points": 1024, "batch_size": 16}
    assert config_digest(base) == config_digest({**base, "batch_size": 64, "num_workers": 8})
    assert config_digest(base) != config_digest({**base, "num_points": 256})


# ---------------------------------------------------------------------------------------------------- task
def test_probe_task_checks_its_inputs_before_reusing_a_finished_job(tmp_path):
    """A finished metrics.json alone is not reused: the job must first say what it would compute from (the reuse
    rule itself: tests/eval/test_probe_resume.py; the reuse path in a real sweep: tests/eval/test_probe_sweep.py)."""
    from omegaconf import OmegaConf

    from gala_exp.eval.probe_task import probe

    (tmp_path / "metrics.json").write_text(json.dumps(
        {"status": "ok", "metrics": {"pos_err_m": 0.01}, "checkpoint": "/c.ckpt"}))
    cfg = OmegaConf.create({"paths": {"output_dir": str(tmp_path)}, "probe": {"method": "no-such-method"}})
    with pytest.raises(ValueError, match="probe.method"):
        probe(cfg)


def test_stage1_sources():
    from omegaconf import OmegaConf

    from gala_exp.eval.probe_task import stage1_sources

    table = {"gala": "/g.ckpt", "gala_wo_pc": "zoo:gala_wo_pc.mini", "opfa": "/o.ckpt"}
    cfg = OmegaConf.create({"zoo": None, "probe": {"method": "gala", "stage1_ckpt": None, "checkpoints": table}})
    assert stage1_sources(cfg) == ("/g.ckpt", None)
    cfg.probe.method = "opfa"
    assert stage1_sources(cfg) == ("/o.ckpt", "zoo:gala_wo_pc.mini")
    cfg.zoo = "opfa.mini"
    assert stage1_sources(cfg)[0] == "zoo:opfa.mini"
    cfg.probe.method, cfg.zoo = "metis", None
    with pytest.raises(ValueError, match="probe.checkpoints.metis"):
        stage1_sources(cfg)


def test_load_stage1_rebuilds_from_the_run_config_and_loads_strictly(tmp_path):
    from omegaconf import OmegaConf

    from gala_exp.eval.probe_task import load_stage1

    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    OmegaConf.save({"model": {"_target_": "torch.nn.Linear", "in_features": 3, "out_features": 2}},
                   run / ".hydra" / "config.yaml")
    ref = nn.Linear(3, 2)
    torch.save({"state_dict": ref.state_dict(), "epoch": 1}, run / "checkpoints" / "last.ckpt")
    model = load_stage1(str(run / "checkpoints" / "last.ckpt"))
    torch.testing.assert_close(model.weight, ref.weight)
    assert not model.training and not any(p.requires_grad for p in model.parameters())
    with pytest.raises(ValueError, match="geometry"):
        load_stage1(str(run / "checkpoints" / "last.ckpt"), expect_geometry="points_shared")
    torch.save({"state_dict": {"weight": ref.weight}}, run / "checkpoints" / "bad.ckpt")
    with pytest.raises(RuntimeError, match="bias"):  # strict: a missing tensor is an error
        load_stage1(str(run / "checkpoints" / "bad.ckpt"))


def test_zoo_source_is_a_clean_call_or_a_clear_error(monkeypatch):
    import importlib.util

    from gala_exp.eval import probe_task

    if importlib.util.find_spec("gala_exp.zoo") is None:
        with pytest.raises(RuntimeError, match="gala_exp.zoo is not available"):
            probe_task.load_stage1("zoo:gala.mini")
    else:
        import gala_exp.zoo as zoo

        monkeypatch.setattr(zoo, "load", lambda name: nn.Linear(1, 1) if name == "gala.mini" else None)
        assert isinstance(probe_task.load_stage1("zoo:gala.mini"), nn.Linear)


# ---------------------------------------------------------------------------------------------------- config
def test_app_b_config_pins_the_paper_numbers(cfg_factory):
    cfg = cfg_factory(["experiment=probe"])
    p = cfg.probe
    assert (p.optim.lr, p.optim.weight_decay, p.batch_size, p.max_epochs, p.patience) == (1e-3, 1e-4, 256, 100, 10)
    assert (p.model.branch_dim, p.model.state_hidden, p.model.head_hidden, p.model.out_dim) == (256, 128, 256, 18)
    assert p.model.dropout == 0.1 and list(p.seeds) == [42, 43, 44]
    es, ck = p.callbacks.early_stopping, p.callbacks.model_checkpoint
    assert (es.monitor, es.mode, es.patience) == ("val/loss", "min", 10)
    assert (ck.monitor, ck.mode, ck.save_top_k) == ("val/loss", "min", 1)
    assert cfg.task._target_ == "gala_exp.eval.probe_task.probe"
    from omegaconf import OmegaConf

    raw = OmegaConf.load(Path(__file__).resolve().parents[2] / "conf" / "probe" / "app_b.yaml")
    assert raw.model.state_dim == 21  # App. B's 21-d state (the mini experiment takes the data's width)
