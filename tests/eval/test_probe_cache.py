"""The motion probe's cached embeddings (gala_exp.eval.probe_cache, App. B): stream assembly, OPFA's pairing with
GALA w/o PC's visual latent, batching by one gather, balanced row sampling, the cache round trip and its digests —
each against a hand computation."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from gala_exp.eval.probe_cache import (
    BalancedRowSampler,
    CachedEmbeddings,
    assemble_streams,
    compute_embeddings,
    config_digest,
    load_or_compute,
    match_rows,
    model_digest,
)
from gala_exp.models.probe.module import streams_for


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
