"""Bridge tokens (App. E-b, Table VII; docs/design.md §10): the spec and code targets of every stage-1 zoo entry, the
tokens' positions, the embedding-row mask under AdamW with weight decay, and the masked cross-entropy."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp import zoo
from gala_exp.models.vla.bridge import (
    BridgeHeads,
    BridgeSpec,
    BridgeStream,
    BridgeTargets,
    add_bridge_tokens,
    bridge_spec,
    bridge_token_names,
    code_targets,
    zero_frozen_rows_,
)
from gala_exp.models.vla.tokenizer import chat_prompts, encode_prompts, tiny_tokenizer
from gala_exp.zoo import fingerprint as fp
from gala_exp.zoo.store import fingerprint_path

# (name, tokens, K) per method: GALA 4 + 4 = Table VII's 8; w/o PC 4; per-hand 4 + 4 + 4; OPFA 4 (w/o PC) + 8 + 8
EXPECTED = {
    "gala.mini": [("visual", 4, 16), ("geometric", 4, 8)],
    "gala_wo_pc.mini": [("visual", 4, 16)],
    "metis.mini": [("visual", 4, 16), ("geometric_left", 4, 8), ("geometric_right", 4, 8)],
    "native_kinematics.mini": [("visual", 4, 16), ("geometric_left", 4, 8), ("geometric_right", 4, 8)],
    "opfa.mini": [("visual", 4, 16), ("geometric_left", 8, 8), ("geometric_right", 8, 8)],
}
N = {"gala.mini": 8, "gala_wo_pc.mini": 4, "metis.mini": 12, "native_kinematics.mini": 12, "opfa.mini": 20}


@pytest.fixture(scope="module")
def stage1():
    return {name: zoo.load(name) for name in EXPECTED}


@pytest.fixture(scope="module")
def inputs():
    return {name: fp.load_file(fingerprint_path(name).read_bytes())[0] for name in EXPECTED}


def _visual_for(name, stage1):
    return stage1["gala_wo_pc.mini"] if name == "opfa.mini" else None


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bridge_spec_and_targets_of_every_zoo_entry(name, stage1, inputs):
    model, visual = stage1[name], _visual_for(name, stage1)
    spec = bridge_spec(model, visual)
    assert [(s.name, s.num_tokens, s.codebook_size) for s in spec.streams] == EXPECTED[name]
    assert spec.num_tokens == N[name]
    batch = inputs[name]
    targets = code_targets(batch, model, visual)
    B = batch["state"].shape[0]
    assert targets.shape == (B, N[name]) and targets.dtype == torch.int64
    # against the tokenizer's own output, laid out by hand
    tok = model.tokenize(batch)
    vis = (visual or model).tokenize(batch)["visual"]
    g = tok.get("geometric")
    want = {"gala.mini": lambda: [vis, g], "gala_wo_pc.mini": lambda: [vis],
            "metis.mini": lambda: [vis, g[:, 0], g[:, 1]], "native_kinematics.mini": lambda: [vis, g[:, 0], g[:, 1]],
            "opfa.mini": lambda: [vis, g[:, 1, 0], g[:, 1, 1]]}[name]()  # OPFA: the goal frame's codes per hand
    assert torch.equal(targets, torch.cat(want, dim=1))
    assert bool((targets >= -1).all())
    # the bound form gives the same and freezes the tokenizer
    bound = BridgeTargets(model, visual)
    assert torch.equal(bound(batch), targets)
    assert not any(p.requires_grad for m in bound.models for p in m.parameters())


def test_absent_codes_are_minus_one(stage1, inputs):
    t = code_targets(inputs["metis.mini"], stage1["metis.mini"])
    valid = stage1["metis.mini"].encode(inputs["metis.mini"])["geometric_mask"]  # (B, 2): hand validity
    for h in range(2):
        cols = t[:, 4 + 4 * h: 8 + 4 * h]
        assert bool((cols[~valid[:, h]] == -1).all()) and bool((cols[valid[:, h]] >= 0).all())
    assert bool((~valid).any())  # the fingerprint holds a one-handed sample


def test_mismatches_are_clear_errors(stage1, inputs):
    with pytest.raises(ValueError, match="pass visual_model"):
        bridge_spec(stage1["opfa.mini"])
    with pytest.raises(ValueError, match="has its own visual latent"):
        bridge_spec(stage1["gala.mini"], stage1["gala_wo_pc.mini"])
    with pytest.raises(TypeError, match="stage-1 tokenizer"):
        bridge_spec(torch.nn.Linear(2, 2))
    gala = bridge_spec(stage1["gala.mini"])
    wrong = BridgeSpec.from_list([{"name": "visual", "num_tokens": 4, "codebook_size": 16}])
    with pytest.raises(ValueError, match=r"names streams \[\('visual', 4, 16\)\] \(N = 4\).*gives.*N = 8"):
        gala.check_matches(wrong)
    with pytest.raises(ValueError, match="the stage-1 tokenizer gives streams"):
        code_targets(inputs["gala.mini"], stage1["gala.mini"], spec=wrong)
    short = BridgeSpec((BridgeStream("visual", 3, 16, "visual"), BridgeStream("geometric", 4, 8, "geometric")))
    with pytest.raises(ValueError, match="stream 'visual'.*codes"):
        code_targets(inputs["gala.mini"], stage1["gala.mini"], spec=short)


def test_bridge_tokens_are_the_last_n_positions_of_left_padded_prompts():
    tok = tiny_tokenizer()
    start, end = add_bridge_tokens(tok, 8)
    assert (start, end) == (len(tok) - 8, len(tok))
    assert add_bridge_tokens(tok, 8) == (start, end)  # idempotent
    suffix = "".join(bridge_token_names(8))
    prompts = chat_prompts(tok, ["x", "pick up the red cup and place it on the shelf", "open the drawer"], [4, 4, 4],
                           suffix=suffix)
    ids, mask = encode_prompts(tok, prompts)
    lengths = mask.sum(1).tolist()
    assert len(set(lengths)) == 3  # three different prompt lengths
    assert bool((ids[:, -8:] == torch.arange(start, end)).all()) and bool(mask[:, -8:].all())
    for row, n in zip(mask, lengths):  # left padding: zeros, then ones
        assert row.tolist() == [0] * (ids.shape[1] - n) + [1] * n
    other = tiny_tokenizer()
    assert len(other) == start  # a fresh tokenizer is untouched


def test_only_bridge_rows_move_under_adamw_with_weight_decay(tiny_vla, batch_factory):
    """One AdamW step with weight decay on the stage-2 loss: of the embedding, only the bridge rows change; the
    rest of the model trains. Without the module's parameter groups the decay would move every row."""
    m = tiny_vla
    start, end = m.model.bridge_rows
    emb = m.model.embedding_weight
    before = emb.detach().clone()
    lm_before = m.model.backbone.eagle_model.language_model.layers[0].mlp.up_proj.weight.detach().clone()
    opt = torch.optim.AdamW(m.param_groups(), lr=1e-2, weight_decay=0.1)
    m.losses(batch_factory(3))["loss"].backward()
    assert bool((emb.grad[:start].abs().sum(1) > 0).any())  # the prompt's rows get gradient from the loss ...
    m.on_before_optimizer_step(opt)  # ... which the module masks before the step
    opt.step()
    changed = (emb.detach() != before).any(dim=1)
    want = torch.zeros_like(changed)
    want[start:end] = True
    assert torch.equal(changed, want)
    assert not torch.equal(m.model.backbone.eagle_model.language_model.layers[0].mlp.up_proj.weight, lm_before)
    # negative control: one plain group with weight decay shrinks the rows that have zero gradients too
    plain = torch.optim.AdamW([p for p in m.parameters() if p.requires_grad], lr=1e-2, weight_decay=0.1)
    opt.zero_grad()
    m.losses(batch_factory(3))["loss"].backward()
    mid = emb.detach().clone()
    plain.step()
    m.on_before_optimizer_step(plain)
    nonzero = mid[:start].abs().sum(1) > 0  # (the pad row is all zeros: decay cannot move it)
    assert bool((emb.detach()[:start] != mid[:start]).any(dim=1)[nonzero].all()) and int(nonzero.sum()) > 400


def test_cross_entropy_against_brute_force_and_absent_codes():
    torch.manual_seed(0)
    spec = BridgeSpec((BridgeStream("visual", 2, 5, "visual"), BridgeStream("geometric_left", 2, 3, "geometric"),
                       BridgeStream("geometric_right", 2, 3, "geometric")))
    heads = BridgeHeads(spec, 16, mode="per_codebook")
    assert set(heads.heads) == {"visual", "geometric"}  # one head per codebook, shared by its streams
    assert heads.heads["geometric"][3].out_features == 3 and heads.heads["visual"][3].out_features == 5
    hidden = torch.randn(3, 6, 16)
    targets = torch.tensor([[0, 4, 1, 2, -1, -1], [3, -1, 0, 0, 2, 1], [-1, -1, -1, -1, -1, -1]])
    out = heads(hidden, targets)
    total, n = 0.0, 0
    for b in range(3):
        for j in range(6):
            if targets[b, j] >= 0:
                head = heads.heads["visual" if j < 2 else "geometric"]
                logp = F.log_softmax(head(hidden[b, j]), -1).detach()
                total -= float(logp[targets[b, j]])
                n += 1
    assert out["loss"].item() == pytest.approx(total / n, rel=1e-5)
    assert int(out["count"]) == n
    none = heads(hidden, torch.full_like(targets, -1))
    assert none["loss"].item() == 0.0 and math.isfinite(none["accuracy"].item())
    with pytest.raises(ValueError, match="outside"):
        heads(hidden, targets.clamp_min(0) + 4)


def test_the_released_single_head_offsets_each_codebook():
    torch.manual_seed(0)
    spec = BridgeSpec((BridgeStream("visual", 4, 16, "visual"), BridgeStream("geometric", 4, 8, "geometric")))
    single = BridgeHeads(spec, 16, mode="single", single_codebook_size=128)
    assert list(single.heads) == ["all"] and single.heads["all"][3].out_features == 128
    assert single.offsets == {"visual": 0, "geometric": 16}
    hidden = torch.randn(2, 8, 16)
    targets = torch.randint(0, 8, (2, 8))
    logits = single.heads["all"](hidden)
    shifted = targets + torch.tensor([0] * 4 + [16] * 4)
    want = F.cross_entropy(logits.flatten(0, 1), shifted.flatten())
    assert single(hidden, targets)["loss"].item() == pytest.approx(want.item(), rel=1e-5)
    with pytest.raises(ValueError, match="codebooks need 24"):
        BridgeHeads(spec, 16, mode="single", single_codebook_size=20)


def test_the_row_mask_on_the_full_gradient_and_on_flattened_shards():
    """Against an independent reference (a row mask built with numpy): the full (V, D) gradient, and every 1-D
    slice of the flattened gradient as FSDP's sharded views hold it (offsets cutting rows in the middle, a shard
    inside the bridge rows, an empty shard)."""
    V, D, start, end = 10, 4, 7, 9
    g = torch.randn(V, D, dtype=torch.float64)
    keep = np.zeros((V, D), dtype=bool)
    keep[start:end] = True
    want = np.where(keep, g.numpy(), 0.0)
    full = zero_frozen_rows_(g.clone(), start, end, (V, D))
    assert np.array_equal(full.numpy(), want)
    flat = g.flatten()
    for lo, hi in [(0, 40), (0, 13), (13, 29), (29, 31), (30, 33), (33, 40), (20, 20), (26, 37)]:
        shard = zero_frozen_rows_(flat[lo:hi].clone(), start, end, (V, D), flat_offset=lo)
        assert np.array_equal(shard.numpy(), want.reshape(-1)[lo:hi]), (lo, hi)
    with pytest.raises(ValueError, match="do not fit"):
        zero_frozen_rows_(g.clone(), 8, 11, (V, D))
    with pytest.raises(ValueError, match="cannot map"):
        zero_frozen_rows_(torch.zeros(5, 8), start, end, (V, D))
    with pytest.raises(ValueError, match="cannot map"):
        zero_frozen_rows_(torch.zeros(8), start, end, (V, D), flat_offset=36)


