"""The stage-2 flow-matching action head (docs/design.md §10): the released layout counted on the meta device, and the
flow-matching math against closed forms and brute force."""

from __future__ import annotations

import math

import pytest
import torch

from gala_testing import record_margin

from gala_exp.models.vla.action_head import (
    FlowMatchingActionHead,
    euler_integrate,
    flow_matching_pair,
    masked_mse,
    sinusoidal_encoding,
    timestep_projection,
)

# docs/design.md §10, counted by hand from the module list (width W = 1536, context C = 2048, FF x4, 32 slots):
#   DiT: timestep encoder 2,755,584 + 8 cross blocks x 34,619,904 + 8 self blocks x 33,047,040 + proj_out 6,295,552
#   state_encoder 54,607,872; action_encoder 232,931,328; action_decoder 37,785,600; position_embedding 1,572,864;
#   vlln 4,096; vl_self_attention 4 x 50,358,272
RELEASED_HEAD_PARAMS = 1_078_721_536
RELEASED_HEAD_KEYS = 314
BY_PREFIX = {"model": 550_386_688, "state_encoder": 54_607_872, "action_encoder": 232_931_328,
             "action_decoder": 37_785_600, "future_tokens": 0, "vlln": 4_096, "vl_self_attention": 201_433_088,
             "position_embedding": 1_572_864}
KEYS_BY_PREFIX = {"model": 232, "state_encoder": 4, "action_encoder": 6, "action_decoder": 4, "future_tokens": 1,
                  "vlln": 2, "vl_self_attention": 64, "position_embedding": 1}

TINY = {"backbone_embedding_dim": 32, "hidden_size": 24, "input_embedding_dim": 32, "num_layers": 4, "num_heads": 4,
            "head_dim": 8, "vl_layers": 1, "vl_heads": 4, "vl_head_dim": 8, "max_num_embodiments": 3, "action_dim": 6,
            "action_horizon": 5, "max_state_dim": 7, "dropout": 0.0, "vl_dropout": 0.0}


@pytest.fixture(scope="module")
def released_head():
    with torch.device("meta"):
        return FlowMatchingActionHead(backbone_embedding_dim=2048)


def test_released_head_has_the_released_parameter_count_and_keys(released_head):
    sd = released_head.state_dict()
    assert sum(p.numel() for p in released_head.parameters()) == RELEASED_HEAD_PARAMS
    assert len(sd) == RELEASED_HEAD_KEYS
    for prefix, n in BY_PREFIX.items():
        assert sum(v.numel() for k, v in sd.items() if k.split(".")[0] == prefix) == n, prefix
    for prefix, n in KEYS_BY_PREFIX.items():
        assert sum(k.split(".")[0] == prefix for k in sd) == n, prefix
    # a few names and shapes of the released checkpoint's action_head.* keys
    shapes = {k: tuple(v.shape) for k, v in sd.items()}
    assert shapes["model.timestep_encoder.timestep_embedder.linear_1.weight"] == (1536, 256)
    assert shapes["model.transformer_blocks.0.attn1.to_k.weight"] == (1536, 2048)  # cross: from the context
    assert shapes["model.transformer_blocks.1.attn1.to_k.weight"] == (1536, 1536)  # self
    assert shapes["model.transformer_blocks.15.ff.net.2.weight"] == (1536, 6144)
    assert shapes["model.transformer_blocks.0.norm1.linear.weight"] == (3072, 1536)
    assert shapes["model.proj_out_1.weight"] == (3072, 1536) and shapes["model.proj_out_2.weight"] == (1024, 1536)
    assert shapes["state_encoder.layer1.W"] == (32, 128, 1024) and shapes["state_encoder.layer2.b"] == (32, 1536)
    assert shapes["action_encoder.W2.W"] == (32, 3072, 1536)
    assert shapes["action_decoder.layer2.W"] == (32, 1024, 128)
    assert shapes["position_embedding.weight"] == (1024, 1536) and shapes["future_tokens.weight"] == (0, 1536)
    assert shapes["vl_self_attention.transformer_blocks.3.attn1.to_out.0.weight"] == (2048, 2048)
    assert shapes["vl_self_attention.transformer_blocks.0.norm1.weight"] == (2048,)
    assert "model.norm_out.weight" not in shapes and "model.transformer_blocks.0.norm3.weight" not in shapes


def test_even_blocks_cross_attend_and_odd_blocks_self_attend():
    torch.manual_seed(0)
    head = FlowMatchingActionHead(**TINY).eval()
    blocks = head.model.transformer_blocks
    assert [b.is_cross for b in blocks] == [True, False, True, False]
    assert [b.attn1.to_k.in_features for b in blocks] == [32, 32, 32, 32]  # C = W here: only behaviour tells
    x, temb = torch.randn(2, 4, 32), torch.randn(2, 32)
    c1, c2 = torch.randn(2, 9, 32), torch.randn(2, 9, 32)
    for i, b in enumerate(blocks):
        same = torch.allclose(b(x, temb, context=c1), b(x, temb, context=c2))
        assert same == (i % 2 == 1), i  # only the cross blocks read the context
    # and the context reaches the output through them
    s, e = torch.randn(2, 7), torch.tensor([0, 2])
    ctx_a, ctx_b = torch.randn(2, 9, 32), torch.randn(2, 9, 32)
    noise = torch.randn(2, 5, 6)
    assert not torch.allclose(head.get_action(ctx_a, s, e, noise=noise), head.get_action(ctx_b, s, e, noise=noise))


def test_timestep_projection_is_the_ddpm_sinusoid():
    t = torch.tensor([0.0, 3.0, 250.0])
    got = timestep_projection(t, 8)  # half = 4, frequencies exp(-ln(1e4) k / 3)
    for i, tv in enumerate(t.tolist()):
        freqs = [math.exp(-math.log(10000.0) * k / 3) for k in range(4)]
        want = [math.cos(tv * f) for f in freqs] + [math.sin(tv * f) for f in freqs]
        assert got[i].tolist() == pytest.approx(want, abs=1e-4)
    enc = sinusoidal_encoding(torch.tensor([[2.0]]), 4)[0, 0]  # [sin(2), sin(2e-2), cos(2), cos(2e-2)]
    assert enc.tolist() == pytest.approx([math.sin(2), math.sin(0.02), math.cos(2), math.cos(0.02)], abs=1e-6)


def test_euler_integration_of_the_exact_velocity_reaches_the_data():
    """On the path x_t = (1 - t) ε + t a the exact velocity is (a - x_t) / (1 - t) = a - ε; Euler is exact on it."""
    torch.manual_seed(0)
    a, eps = torch.randn(3, 5, 6), torch.randn(3, 5, 6)
    for steps in (1, 4, 7):
        out = euler_integrate(lambda x, t: (a - x) / (1 - t), eps, steps)
        torch.testing.assert_close(out, a, rtol=1e-5, atol=1e-5)
    x_t, target = flow_matching_pair(a, eps, torch.tensor([0.0, 0.5, 1.0]))
    torch.testing.assert_close(x_t[0], eps[0])
    torch.testing.assert_close(x_t[2], a[2])
    torch.testing.assert_close(x_t[1], 0.5 * (a[1] + eps[1]))
    torch.testing.assert_close(target, a - eps)
    with pytest.raises(ValueError, match="num_steps"):
        euler_integrate(lambda x, t: x, eps, 0)


def test_get_action_integrates_four_euler_steps_at_the_released_timesteps(monkeypatch):
    torch.manual_seed(0)
    head = FlowMatchingActionHead(**TINY).eval()
    a = torch.randn(2, 5, 6)
    calls = []

    def oracle(ctx, cmask, sf, x, bucket, emb):  # the exact velocity toward a, seen through the buckets
        calls.append(bucket.tolist())
        t = bucket[0].item() / head.num_timestep_buckets
        return (a - x) / (1 - t)

    monkeypatch.setattr(head, "velocity", oracle)
    eps = torch.randn(2, 5, 6)
    out = head.get_action(torch.randn(2, 3, 32), torch.randn(2, 7), torch.tensor([0, 1]), noise=eps)
    assert calls == [[0, 0], [250, 250], [500, 500], [750, 750]]
    torch.testing.assert_close(out, a, rtol=1e-5, atol=1e-5)


def test_training_time_distribution_is_the_shifted_beta():
    """P(t <= x) = P(u >= s (1 - x)) = 1 - (s (1 - x))^1.5 for u ~ Beta(1.5, 1) (CDF u^1.5)."""
    torch.manual_seed(0)
    head = FlowMatchingActionHead(**TINY)
    t = head.sample_time(40_000)
    s = 0.999
    assert float(t.min()) >= (s - 1) / s - 1e-7 and float(t.max()) <= 1.0
    for x in (0.05, 0.2, 0.4, 0.6, 0.8, 0.95):
        want = 1 - (s * (1 - x)) ** 1.5
        assert float((t <= x).float().mean()) == pytest.approx(want, abs=0.01)
    assert head.bucket(torch.tensor([0.0, 0.2505, 0.999, 1.0, -0.0005])).tolist() == [0, 250, 999, 1000, 0]


def test_masked_mse_against_brute_force():
    torch.manual_seed(1)
    pred, target = torch.randn(3, 4, 5), torch.randn(3, 4, 5)
    mask = torch.rand(3, 4, 5) > 0.6
    total, n = 0.0, 0
    for idx in range(pred.numel()):
        i, r = divmod(idx, 20)
        j, k = divmod(r, 5)
        if mask[i, j, k]:
            total += (pred[i, j, k].item() - target[i, j, k].item()) ** 2
            n += 1
    assert masked_mse(pred, target, mask).item() == pytest.approx(total / n, rel=1e-6)
    pred.requires_grad_(True)
    zero = masked_mse(pred, target, torch.zeros_like(mask))  # nothing valid: 0, not NaN, still differentiable
    assert zero.item() == 0.0
    zero.backward()
    assert torch.equal(pred.grad, torch.zeros_like(pred))
    with pytest.raises(ValueError, match="one shape"):
        masked_mse(pred, target, mask[:, :2])


def test_training_loss_is_the_masked_mse_of_the_velocity_and_ignores_padded_entries():
    torch.manual_seed(2)
    head = FlowMatchingActionHead(**TINY).eval()
    B = 3
    ctx, state, emb = torch.randn(B, 6, 32), torch.randn(B, 7), torch.tensor([0, 1, 2])
    action, noise, t = torch.randn(B, 5, 6), torch.randn(B, 5, 6), torch.tensor([0.1, 0.5, 0.9])
    mask = torch.ones(B, 5, 6, dtype=torch.bool)
    mask[:, :, 4:] = False  # padded action dims
    mask[2] = False         # a sample without actions
    out = head(ctx, state, action, mask, emb, noise=noise, t=t)
    torch.testing.assert_close(out["target"][mask], (action - noise)[mask])
    assert out["loss"].item() == pytest.approx(masked_mse(out["pred"], out["target"], mask).item())
    # garbage in the padded entries changes nothing
    dirty = action.clone()
    dirty[~mask] = float("nan")
    out2 = head(ctx, state, dirty, mask, emb, noise=noise, t=t)
    assert torch.isfinite(out2["loss"]) and out2["loss"].item() == pytest.approx(
        masked_mse(out2["pred"], out2["target"], mask).item())


def test_context_padding_is_masked_out_when_asked():
    torch.manual_seed(3)
    head = FlowMatchingActionHead(**TINY).eval()
    ctx, state, emb, noise = torch.randn(2, 6, 32), torch.randn(2, 7), torch.tensor([0, 1]), torch.randn(2, 5, 6)
    mask = torch.ones(2, 6, dtype=torch.bool)
    mask[:, :2] = False  # left padding
    other = ctx.clone()
    other[:, :2] = 100 * torch.randn(2, 2, 32)
    a1 = head.get_action(ctx, state, emb, mask, noise=noise)
    torch.testing.assert_close(head.get_action(other, state, emb, mask, noise=noise), a1)
    # the same context without its padding gives the same actions
    torch.testing.assert_close(head.get_action(ctx[:, 2:], state, emb, mask[:, 2:], noise=noise), a1)
    head.mask_context = False  # GR00T's behaviour: padding is attended to
    assert not torch.allclose(head.get_action(other, state, emb, mask, noise=noise),
                              head.get_action(ctx, state, emb, mask, noise=noise))


def test_per_embodiment_weights_are_selected_by_id():
    torch.manual_seed(4)
    head = FlowMatchingActionHead(**TINY).eval()
    ctx, state, noise = torch.randn(1, 6, 32), torch.randn(1, 7), torch.randn(1, 5, 6)
    outs = [head.get_action(ctx, state, torch.tensor([e]), noise=noise) for e in range(3)]
    assert not torch.allclose(outs[0], outs[1])
    with torch.no_grad():
        head.action_decoder.layer2.W[2].mul_(2.0)  # slot 2 only
    torch.testing.assert_close(head.get_action(ctx, state, torch.tensor([0]), noise=noise), outs[0])
    assert not torch.allclose(head.get_action(ctx, state, torch.tensor([2]), noise=noise), outs[2])


def test_bad_inputs_are_clear_errors():
    head = FlowMatchingActionHead(**TINY)
    ctx, state = torch.randn(2, 6, 32), torch.randn(2, 7)
    with pytest.raises(ValueError, match="embodiment_id must lie in"):
        head.get_action(ctx, state, torch.tensor([0, 3]))
    with pytest.raises(ValueError, match="state must be"):
        head.get_action(ctx, torch.randn(2, 8), torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="at least one valid context"):
        head.get_action(ctx, state, torch.tensor([0, 1]), torch.zeros(2, 6, dtype=torch.bool))
    with pytest.raises(ValueError, match="action must be"):
        head(ctx, state, torch.randn(2, 4, 6), torch.ones(2, 4, 6, dtype=torch.bool), torch.tensor([0, 1]))
    with pytest.raises(ValueError, match="input_embedding_dim"):
        FlowMatchingActionHead(**{**TINY, "head_dim": 4})
    with pytest.raises(ValueError, match="vl_self_attention"):
        FlowMatchingActionHead(**{**TINY, "vl_head_dim": 4})


def test_per_embodiment_layers_start_at_the_configured_std():
    from gala_exp.models.vla.action_head import CategorySpecificLinear

    torch.manual_seed(0)
    fan_in = CategorySpecificLinear(2, 256, 512, init_std=None)
    gr00t = CategorySpecificLinear(2, 256, 512)
    assert abs(float(fan_in.W.std()) - 256 ** -0.5) < 0.02 * 256 ** -0.5
    assert abs(float(gr00t.W.std()) - 0.02) < 0.02 * 0.02
    head = FlowMatchingActionHead(**{**TINY, "category_init_std": None})
    for name, p in head.named_parameters():
        if name.endswith(".W"):
            assert abs(float(p.std()) - p.shape[1] ** -0.5) < 0.1 * p.shape[1] ** -0.5, name


def _synthetic_conditional(n: int, seed: int, dims: int = 4):
    """Action chunks that are a fixed smooth function of the state (8 valid of 128 action dims, ``dims`` valid of
    128 state dims), normalised to unit std: learnable only through the state token."""
    g = torch.Generator().manual_seed(1000 + seed)
    W, V = torch.randn(dims, 8, generator=g), torch.randn(dims, 8, generator=g)
    s = torch.zeros(n, 128)
    s[:, :dims] = torch.rand(n, dims, generator=g) * 2 - 1
    h = torch.linspace(0, 1, 16)[None, :, None]
    a = torch.zeros(n, 16, 128)
    a[:, :, :8] = torch.tanh(s[:, :dims] @ W)[:, None] + h * (s[:, :dims] @ V)[:, None] / 2
    a = a / a[:, :, :8].std()
    mask = torch.zeros(n, 16, 128, dtype=torch.bool)
    mask[:, :, :8] = True
    return s, a, mask


@pytest.mark.parametrize("seed", [0, *(pytest.param(s, marks=pytest.mark.slow) for s in (1, 2, 3, 4))])
def test_the_tiny_head_learns_actions_from_the_state(seed, one_thread, record_property):
    """The CPU default head (conf/model/action_head/tiny.yaml sizes, fan-in init) learns a state -> chunk map in
    400 steps: its 4-step inference on 32 held-out states ends below the mean-action baseline (measured over seeds
    0-4: 0.49-0.72 of it; asserted < 0.9). With GR00T's 0.02 init the same run stays above the baseline (1.48-1.77
    of it, measured on a 16-d version of this task), which is what the fan-in reading fixes. The context is noise,
    so only the state can explain the actions."""
    torch.manual_seed(seed)
    head = FlowMatchingActionHead(backbone_embedding_dim=128, hidden_size=64, input_embedding_dim=64, num_layers=2,
                                  num_heads=4, head_dim=16, vl_layers=1, vl_heads=4, vl_head_dim=32, dropout=0.0,
                                  vl_dropout=0.0, category_init_std=None)
    s, a, m = _synthetic_conditional(160, seed)
    ids = torch.full((160,), 24)
    ctx = torch.randn(160, 4, 128)
    opt = torch.optim.AdamW(head.parameters(), lr=1e-3, weight_decay=1e-5)
    for _ in range(400):
        i = torch.randint(0, 128, (32,))
        loss = head(ctx[i], s[i], a[i], m[i], ids[i])["loss"]
        opt.zero_grad()
        loss.backward()
        opt.step()
    head.eval()
    te = slice(128, 160)
    pred = head.get_action(ctx[te], s[te], ids[te], generator=torch.Generator().manual_seed(7))
    err = float(((pred - a[te]) ** 2)[m[te]].mean())
    mean_baseline = float(((a[:128][m[:128]].mean() - a[te]) ** 2)[m[te]].mean())
    record_margin(record_property, "tiny_head_error_over_mean_baseline", err / mean_baseline, 0.9)
    assert err < 0.9 * mean_baseline, (err, mean_baseline)
