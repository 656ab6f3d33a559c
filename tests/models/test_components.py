"""Stage-1 components against independent references: closed forms, brute force, the official DINOv2 key layout."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gala_exp.models.components.decoders import FoldingDecoder, PointOffsetDecoder, VisualDecoder, fibonacci_sphere
from gala_exp.models.components.points import PointNetEncoder, PointTransformerEncoder, farthest_point_sample
from gala_exp.models.components.quantizer import VectorQuantizer
from gala_exp.models.components.transformer import SpatioTemporalTransformer
from gala_exp.models.components.visual import ConvSmall, DINOv2, imagenet_normalize


# Small models: single-threaded (see the `one_thread` fixture in tests/conftest.py).
pytestmark = pytest.mark.usefixtures("one_thread")


def _images(b=2, h=64, w=64, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randint(0, 256, (b, 3, h, w), dtype=torch.uint8, generator=g)


# ----------------------------------------------------------------------------------------------------- visual
def test_imagenet_normalisation_closed_form():
    img = _images(1, 4, 4)
    x = img.double() / 255.0
    mean = torch.tensor([0.485, 0.456, 0.406], dtype=torch.float64).view(1, 3, 1, 1)
    std = torch.tensor([0.229, 0.224, 0.225], dtype=torch.float64).view(1, 3, 1, 1)
    torch.testing.assert_close(imagenet_normalize(img).double(), (x - mean) / std, rtol=0, atol=1e-6)
    # float input is taken as 0..1, so uint8 / 255 gives the same result
    torch.testing.assert_close(imagenet_normalize(img.float() / 255.0), imagenet_normalize(img))


def test_conv_small_shapes_and_dtype_handling():
    enc = ConvSmall(out_dim=32, channels=(8, 16, 16, 16))
    img = _images(3, 64, 48)
    tokens = enc(img)
    assert tokens.shape == (3, (64 // 16) * (48 // 16), 32)
    torch.testing.assert_close(enc(img.float() / 255.0), tokens)
    assert enc.out_dim == 32 and all(p.requires_grad for p in enc.parameters())


def _tiny_dinov2(**kw):
    return DINOv2("vits14", random_init=True, embed_dim=64, depth=2, num_heads=2, img_size=56, **kw)


def _official_keys(depth: int, registers: bool, ffn: str = "mlp") -> set[str]:
    """The key layout of the official DINOv2 checkpoints (dinov2_vit*14_pretrain.pth), typed out by hand."""
    keys = {"cls_token", "pos_embed", "mask_token", "patch_embed.proj.weight", "patch_embed.proj.bias",
            "norm.weight", "norm.bias"}
    if registers:
        keys.add("register_tokens")
    mlp = ("mlp.fc1.weight", "mlp.fc1.bias", "mlp.fc2.weight", "mlp.fc2.bias") if ffn == "mlp" else \
        ("mlp.w12.weight", "mlp.w12.bias", "mlp.w3.weight", "mlp.w3.bias")
    per_block = ("norm1.weight", "norm1.bias", "attn.qkv.weight", "attn.qkv.bias", "attn.proj.weight",
                 "attn.proj.bias", "ls1.gamma", "norm2.weight", "norm2.bias", *mlp, "ls2.gamma")
    keys |= {f"blocks.{i}.{k}" for i in range(depth) for k in per_block}
    return keys


def test_dinov2_state_dict_keys_and_shapes_match_the_official_layout():
    m = _tiny_dinov2()
    sd = m.state_dict()
    assert set(sd) == _official_keys(2, registers=False)
    assert sd["pos_embed"].shape == (1, 1 + 4 * 4, 64)
    assert sd["patch_embed.proj.weight"].shape == (64, 3, 14, 14)
    assert sd["blocks.1.attn.qkv.weight"].shape == (192, 64)
    assert sd["blocks.0.ls1.gamma"].shape == (64,)
    assert sd["mask_token"].shape == (1, 64)
    reg = _tiny_dinov2(num_register_tokens=4)
    assert set(reg.state_dict()) == _official_keys(2, registers=True)
    assert reg.state_dict()["register_tokens"].shape == (1, 4, 64)


def test_dinov2_full_size_architectures_match_the_checkpoints():
    # Built on the meta device: shapes only, no memory. Numbers are those of the released checkpoints.
    with torch.device("meta"):
        s = DINOv2("vits14", random_init=True)
        g = DINOv2("vitg14", random_init=True)
    sd = s.state_dict()
    assert set(sd) == _official_keys(12, registers=False)
    assert sd["pos_embed"].shape == (1, 1370, 384)  # 37 x 37 patches at 518 px + cls
    assert sd["blocks.11.mlp.fc1.weight"].shape == (1536, 384)
    assert sum(p.numel() for p in s.parameters()) == 22_056_576
    gsd = g.state_dict()
    assert set(gsd) == _official_keys(40, registers=False, ffn="swiglu")
    assert gsd["blocks.0.mlp.w12.weight"].shape == (8192, 1536)  # SwiGLU hidden 4096, fused gate + value
    assert gsd["blocks.0.mlp.w3.weight"].shape == (1536, 4096)


def test_dinov2_strict_round_trip_frozen_and_normalised(tmp_path):
    torch.manual_seed(0)
    m = _tiny_dinov2()
    path = tmp_path / "dinov2_vits14_pretrain.pth"
    torch.save(m.state_dict(), path)
    loaded = DINOv2("vits14", weights=str(path), embed_dim=64, depth=2, num_heads=2, img_size=56)
    for k, v in m.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v), k
    img = _images(2, 28, 42)  # a 2 x 3 patch grid: positional embedding interpolated from 4 x 4
    out = loaded(img)
    assert out.shape == (2, 6, 64)
    # frozen: no gradients, and .train() does not leave eval mode
    assert not any(p.requires_grad for p in loaded.parameters())
    loaded.train()
    assert not loaded.training
    # ImageNet normalisation happens inside forward
    x = (img.float() / 255.0 - torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)) / \
        torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
    torch.testing.assert_close(out, loaded.forward_features(x)["patch"])
    # at the pretraining grid the positional embedding is used as stored
    assert torch.equal(loaded.interpolate_pos_encoding(4, 4, torch.float32), loaded.pos_embed)
    # a checkpoint that does not match fails loudly (strict), naming the file
    sd = m.state_dict()
    sd.pop("mask_token")
    torch.save(sd, tmp_path / "bad.pth")
    with pytest.raises(RuntimeError, match="bad.pth"):
        DINOv2("vits14", weights=str(tmp_path / "bad.pth"), embed_dim=64, depth=2, num_heads=2, img_size=56)


def test_dinov2_missing_weights_say_where_to_put_them(tmp_path):
    where = tmp_path / "weights" / "dinov2_vits14_pretrain.pth"
    with pytest.raises(FileNotFoundError, match=r"dinov2_vits14_pretrain\.pth") as err:
        DINOv2("vits14", weights=str(where))
    assert str(where) in str(err.value) and "Nothing is downloaded" in str(err.value)
    with pytest.raises(ValueError, match="random_init"):
        DINOv2("vits14", weights=None)
    with pytest.raises(ValueError, match="divisible"):
        _tiny_dinov2()(_images(1, 30, 28))


# ----------------------------------------------------------------------------------------------------- points
def _cloud(b=3, n=256, seed=0):
    return torch.randn(b, n, 3, generator=torch.Generator().manual_seed(seed))


@pytest.mark.parametrize("pooling", ["max", "avg", "max+avg"])
def test_pointnet_shapes_and_permutation_invariance(pooling):
    torch.manual_seed(0)
    enc = PointNetEncoder(out_dim=32, hidden=(16, 32), num_tokens=5, pooling=pooling)
    pts = _cloud()
    out = enc(pts)
    assert out.shape == (3, 5, 32)
    perm = torch.randperm(pts.shape[1])
    torch.testing.assert_close(enc(pts[:, perm]), out, atol=1e-5, rtol=1e-5)
    assert not torch.allclose(enc(pts * 1.5), out, atol=1e-3)  # and it does look at the points


@pytest.mark.parametrize("cls", [PointNetEncoder, PointTransformerEncoder])
def test_point_encoders_zero_invalid_clouds_without_leaks(cls):
    torch.manual_seed(0)
    enc = cls(out_dim=32, num_tokens=4) if cls is PointNetEncoder else cls(out_dim=32, num_groups=8, group_size=16,
                                                                            depth=1, num_tokens=4)
    pts = _cloud(4, 64).requires_grad_(True)
    mask = torch.tensor([True, False, True, False])
    with torch.no_grad():
        poisoned = pts.detach().clone()
        poisoned[~mask] = float("nan")
    out = enc(pts, mask)
    assert torch.equal(out[~mask], torch.zeros_like(out[~mask]))
    torch.testing.assert_close(enc(poisoned, mask), out)  # NaN in invalid slots never reaches the output
    (out * torch.randn_like(out)).sum().backward()  # a plain sum is constant under the final LayerNorm
    assert torch.equal(pts.grad[~mask], torch.zeros_like(pts.grad[~mask]))
    assert pts.grad[mask].abs().sum() > 0


def test_point_transformer_shapes_and_permutation_invariance():
    torch.manual_seed(0)
    enc = PointTransformerEncoder(out_dim=32, num_groups=16, group_size=16, depth=1, num_tokens=3).eval()
    pts = _cloud(2, 128)
    out = enc(pts)
    assert out.shape == (2, 3, 32)
    perm = torch.randperm(128)
    torch.testing.assert_close(enc(pts[:, perm]), out, atol=1e-4, rtol=1e-4)


def test_farthest_point_sample_matches_a_brute_force_greedy_reference():
    pts = _cloud(2, 50, seed=3)
    got = farthest_point_sample(pts, 10)
    for b in range(2):
        p = pts[b].double().numpy()
        chosen = [int(np.argmax(((p - p.mean(0)) ** 2).sum(1)))]
        while len(chosen) < 10:
            d = np.min([((p - p[c]) ** 2).sum(1) for c in chosen], axis=0)
            chosen.append(int(np.argmax(d)))
        assert got[b].tolist() == chosen


# ----------------------------------------------------------------------------------------------------- quantizer
def _vq(**kw):
    torch.manual_seed(0)
    return VectorQuantizer(num_codes=kw.pop("num_codes", 6), dim=kw.pop("dim", 5), **kw)


def test_nearest_code_is_the_brute_force_argmin_and_loss_is_the_closed_form():
    vq = _vq(commitment=0.25)
    z = torch.randn(40, 5, generator=torch.Generator().manual_seed(1))
    out = vq(z, update=False)
    E = vq.codebook.detach()
    brute = ((z[:, None, :] - E[None]) ** 2).sum(-1).argmin(dim=1)
    assert torch.equal(out.indices, brute)
    torch.testing.assert_close(out.quantized, E[brute])
    expected = (1 + 0.25) * ((z - E[brute]) ** 2).mean()  # |sg z - e|^2 + beta |z - sg e|^2, channel mean
    torch.testing.assert_close(out.loss, expected)


def test_cosine_factorised_lookup_is_the_brute_force_max_cosine_and_loss_is_2_minus_2cos():
    vq = _vq(num_codes=6, dim=5, lookup_dim=3, cosine=True, commitment=0.25)
    z = torch.randn(40, 5, generator=torch.Generator().manual_seed(2))
    out = vq(z, update=False)
    W, b = vq.in_proj.weight.detach(), vq.in_proj.bias.detach()
    zl = z @ W.T + b  # (40, 3) in the lookup space
    E = vq.codebook.detach()
    cos = (zl / zl.norm(dim=1, keepdim=True)) @ (E / E.norm(dim=1, keepdim=True)).T  # (40, 6)
    best = cos.argmax(dim=1)
    assert torch.equal(out.indices, best)
    # |z^ - e^|^2 = 2 - 2 cos for unit vectors; channel mean over L = 3; codebook + beta commitment terms
    expected = (1 + 0.25) * (2 - 2 * cos.gather(1, best[:, None])).mean() / 3
    torch.testing.assert_close(out.loss, expected)
    # the output is the chosen unit code projected back to D = 5
    e = E[best] / E[best].norm(dim=1, keepdim=True)
    torch.testing.assert_close(out.quantized, e @ vq.out_proj.weight.detach().T + vq.out_proj.bias.detach())


def test_factorised_lookup_passes_gradients_through_both_projections_and_restarts_in_lookup_space():
    vq = _vq(num_codes=4, dim=6, lookup_dim=2, dead_code_threshold=1, init_from_data=True)
    vq.train()
    z = torch.randn(10, 6, requires_grad=True)
    out = vq(z)
    # init_from_data: every code is one of the projected inputs (lookup space, L = 2)
    zl = (z @ vq.in_proj.weight.T + vq.in_proj.bias).detach()
    d = torch.cdist(vq.codebook.detach(), zl)
    assert vq.codebook.shape == (4, 2) and bool((d.min(dim=1).values < 1e-6).all())
    (out.quantized.sum() + out.loss).backward()
    assert z.grad is not None and z.grad.abs().sum() > 0
    assert vq.in_proj.weight.grad.abs().sum() > 0 and vq.out_proj.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="lookup_dim"):
        VectorQuantizer(4, 6, lookup_dim=7)


def test_entropy_regulariser_is_the_closed_form_and_spreads_code_usage():
    z = torch.randn(30, 5, generator=torch.Generator().manual_seed(3))
    mask = torch.ones(30, dtype=torch.bool)
    mask[::7] = False
    plain = _vq(commitment=0.25)(z, mask, update=False, reduction="none")
    vq = _vq(commitment=0.25, entropy_weight=0.3, entropy_temperature=0.5)
    out = vq(z, mask, update=False, reduction="none")
    # numpy reference: soft assignments over squared distances, per-vector entropy minus the valid-mean's entropy
    zn, E, mn = z.numpy().astype(np.float64), vq.codebook.detach().numpy().astype(np.float64), mask.numpy()
    logits = -((zn[:, None] - E[None]) ** 2).sum(-1) / 0.5
    p = np.exp(logits - logits.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    h = -(p * np.log(p)).sum(1)
    pm = p[mn].mean(0)
    extra = np.where(mn, 0.3 * (h + (pm * np.log(pm)).sum()), 0.0)
    torch.testing.assert_close(out.loss - plain.loss, torch.from_numpy(extra).float(), atol=1e-5, rtol=1e-4)
    assert torch.equal(out.indices, plain.indices)  # the lookup itself is unchanged
    # behaviour: gradient steps on latents that all sit on one code spread them over several codes
    vq = VectorQuantizer(4, 2, entropy_weight=1.0, entropy_temperature=0.5, init_from_data=False)
    with torch.no_grad():
        vq.codebook.copy_(torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]]))
    vq.codebook.requires_grad_(False)
    lat = (0.05 * torch.randn(64, 2, generator=torch.Generator().manual_seed(4))).requires_grad_(True)
    assert vq(lat, update=False).indices.unique().numel() == 1
    opt = torch.optim.SGD([lat], lr=0.5)
    for _ in range(200):
        opt.zero_grad()
        vq(lat, update=False).loss.backward()
        opt.step()
    assert vq(lat, update=False).indices.unique().numel() >= 3


def test_straight_through_gradient_is_the_identity():
    vq = _vq()
    z = torch.randn(3, 7, 5, requires_grad=True)
    g = torch.randn(3, 7, 5)
    (vq(z, update=False).quantized * g).sum().backward()
    torch.testing.assert_close(z.grad, g, rtol=0, atol=0)


def test_perplexity_is_exp_entropy_of_a_known_assignment():
    vq = _vq(num_codes=4, dim=4)
    with torch.no_grad():
        vq.codebook.copy_(10 * torch.eye(4))
    z = torch.stack([10 * torch.eye(4)[0]] * 3 + [10 * torch.eye(4)[1]]) + 0.01  # counts 3, 1, 0, 0
    stats = vq(z, update=False).stats
    p = torch.tensor([0.75, 0.25])
    torch.testing.assert_close(stats["perplexity"], torch.exp(-(p * p.log()).sum()))
    assert int(stats["used_codes"]) == 2


def test_masked_inputs_are_excluded_from_loss_and_stats():
    vq = _vq(num_codes=4, dim=4)
    with torch.no_grad():
        vq.codebook.copy_(torch.eye(4))
    z = torch.eye(4)[[0, 0, 1, 2]].clone()
    mask = torch.tensor([True, True, False, False])
    z[2:] = float("nan")  # masked entries may hold anything
    out = vq(z, mask, update=False)
    assert out.indices.tolist() == [0, 0, -1, -1]
    assert torch.equal(out.quantized[2:], torch.zeros(2, 4))
    assert float(out.loss.detach()) == 0.0 and float(out.stats["perplexity"]) == 1.0
    per = vq(z, mask, update=False, reduction="none").loss
    assert per.shape == (4,) and torch.isfinite(per).all()


def test_dead_codes_restart_from_current_encoder_outputs_in_training_only():
    vq = _vq(num_codes=4, dim=3, dead_code_threshold=2, init_from_data=False)
    with torch.no_grad():
        vq.codebook.copy_(torch.tensor([[0.0, 0, 0], [5, 5, 5], [-5, 5, 5], [5, -5, 5]]))
    near0 = torch.randn(8, 3, generator=torch.Generator().manual_seed(2)) * 0.01
    for _ in range(2):  # codes 1..3 unused twice -> dead
        stats = vq(near0, update=True).stats
    assert int(stats["dead_codes"]) == 3
    before = vq.codebook.detach().clone()
    for _ in range(3):  # eval / update=False never restarts
        vq(near0, update=False)
    assert torch.equal(vq.codebook.detach(), before)
    batch = torch.randn(8, 3, generator=torch.Generator().manual_seed(3))
    stats = vq(batch, update=True).stats
    assert int(stats["restarted"]) == 3
    new = vq.codebook.detach()[1:]
    # every restarted code is one of this batch's encoder outputs, and they are distinct ones
    hits = [(row == batch).all(dim=1).nonzero().squeeze(1).tolist() for row in new]
    assert all(len(h) == 1 for h in hits) and len({h[0] for h in hits}) == 3
    assert torch.equal(vq.codebook.detach()[0], before[0])


def test_init_from_data_sets_every_code_from_the_first_training_batch():
    vq = _vq(num_codes=4, dim=3)
    z = torch.randn(10, 3, generator=torch.Generator().manual_seed(4))
    vq(z, update=False)
    assert not bool(vq.initialized)
    vq(z, update=True)
    assert bool(vq.initialized)
    assert all((row == z).all(dim=1).any() for row in vq.codebook.detach())


def test_ema_update_matches_the_closed_form():
    d, eps = 0.9, 1e-5
    vq = _vq(num_codes=2, dim=2, ema=True, ema_decay=d, eps=eps, init_from_data=False, restart=False)
    vq.codebook.copy_(torch.tensor([[0.0, 0.0], [10.0, 10.0]]))
    vq.ema_sum.copy_(vq.codebook)
    z = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # all nearest to code 0
    vq(z, update=True)
    count = torch.tensor([d * 1 + (1 - d) * 3, d * 1 + (1 - d) * 0])
    s0 = d * torch.tensor([0.0, 0.0]) + (1 - d) * z.sum(0)
    n = count.sum()
    smoothed0 = (count[0] + eps) / (n + 2 * eps) * n
    torch.testing.assert_close(vq.codebook[0], s0 / smoothed0)


def _ddp_worker(rank: int, world: int, init_file: str, queue) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    torch.manual_seed(100 + rank)  # ranks draw different candidates; only rank 0's may be used
    vq = VectorQuantizer(4, 3, dead_code_threshold=1, init_from_data=False)
    with torch.no_grad():
        vq.codebook.copy_(torch.tensor([[0.0, 0, 0], [9, 9, 9], [-9, 9, 9], [9, -9, 9]]))
    # rank 0 uses only code 0, rank 1 also code 1: the all-reduced counts leave codes 2, 3 dead on both ranks
    z = torch.zeros(4, 3) + 0.01 * rank
    if rank == 1:
        z[0] = torch.tensor([9.0, 9, 9])
    vq(z, update=True)
    cand = torch.randn(6, 3) + 100 * (rank + 1)
    vq(cand, update=True)
    # numpy arrays travel by value: a torch tensor travels as a shared-memory handle the receiver fetches from this
    # process, which may have exited by then (FileNotFoundError in queue.get, seen once in a full suite run)
    queue.put((rank, vq.codebook.detach().numpy().copy(), cand.numpy().copy()))
    dist.destroy_process_group()


def test_dead_code_restart_is_identical_across_ddp_ranks(tmp_path):
    import torch.multiprocessing as mp

    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_ddp_worker, args=(r, 2, str(tmp_path / "pg"), queue)) for r in range(2)]
    for p in procs:
        p.start()
    results = {r: (torch.from_numpy(cb), torch.from_numpy(cand))
               for r, cb, cand in (queue.get(timeout=120) for _ in procs)}
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    (cb0, cand0), (cb1, _) = results[0], results[1]
    assert torch.equal(cb0, cb1)  # one codebook on every rank
    assert torch.equal(cb0[:2], torch.tensor([[0.0, 0, 0], [9, 9, 9]]))  # used codes untouched
    for row in cb0[2:]:  # restarted from rank 0's encoder outputs
        assert (row == cand0).all(dim=1).any()


# ----------------------------------------------------------------------------------------------------- transformer
def _context(B=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    tokens = torch.randn(B, 10, 16, generator=g)
    # 4 image tokens (stream 0), 3 left-hand tokens (stream 1), 3 right-hand tokens (stream 2); start/goal halves
    stream = torch.tensor([0, 0, 0, 0, 1, 1, 1, 2, 2, 2])
    time = torch.tensor([0, 0, 1, 1, 0, 1, 1, 0, 1, 1])
    mask = torch.ones(B, 10, dtype=torch.bool)
    return tokens, mask, time, stream


@pytest.mark.parametrize("cross_modal", [False, True])
def test_transformer_streams_and_masks_isolate_what_they_should(cross_modal):
    torch.manual_seed(0)
    tf = SpatioTemporalTransformer(dim=16, depth=2, num_heads=2, num_visual_queries=4, num_geometric_queries=3,
                                   cross_modal=cross_modal)
    tokens, mask, time, stream = _context()
    vis, geo = tf(tokens, mask, time, stream, visual=True, num_geometric_streams=2)
    assert vis.shape == (2, 4, 16) and geo.shape == (2, 2, 3, 16)

    def run(t, m=mask):
        return tf(t, m, time, stream, visual=True, num_geometric_streams=2)

    right_changed = tokens.clone()
    right_changed[:, 7:] += 5.0 * torch.randn(2, 3, 16)  # not a constant shift: pre-LN would erase that
    v2, g2 = run(right_changed)
    torch.testing.assert_close(v2, vis)  # the visual latent never reads geometry
    torch.testing.assert_close(g2[:, 0], geo[:, 0])  # the left stream never reads the right hand
    assert not torch.allclose(g2[:, 1], geo[:, 1])
    image_changed = tokens.clone()
    image_changed[:, :4] += 5.0 * torch.randn(2, 4, 16)
    _, g3 = run(image_changed)
    assert torch.allclose(g3, geo) is (not cross_modal)  # geometry reads images only with cross_modal
    # masked tokens are invisible: whatever they hold, the latents stay the same
    m = mask.clone()
    m[:, 5] = False
    poisoned = tokens.clone()
    poisoned[:, 5] = 1e4 * torch.randn(2, 16)
    va, ga = run(tokens, m)
    vb, gb = run(poisoned, m)
    torch.testing.assert_close(ga, gb)
    torch.testing.assert_close(va, vb)


def test_transformer_motion_tokens_are_normalised_pair_differences():
    torch.manual_seed(0)
    tf = SpatioTemporalTransformer(dim=16, depth=1, num_heads=2, num_visual_queries=2, num_geometric_queries=2,
                                   motion_tokens=True)
    tokens, mask, time, stream = _context()
    mask[1, 9] = False  # an invalid goal token: its motion token is invalid too
    with pytest.raises(ValueError, match="motion_tokens"):  # 4 start and 6 goal tokens cannot pair
        tf(tokens, mask, time, stream, visual=True, num_geometric_streams=2)
    # a balanced context: 2 image, 2 left, 1 right tokens per frame; brute force: the k-th start token pairs with
    # the k-th goal token
    stream = torch.tensor([0, 0, 0, 0, 1, 1, 1, 1, 2, 2])
    time = torch.tensor([0, 0, 1, 1, 0, 0, 1, 1, 0, 1])
    t2, m2, time2, s2 = tf._with_motion(tokens, mask, time, stream)
    starts, goals = [0, 1, 4, 5, 8], [2, 3, 6, 7, 9]
    assert t2.shape == (2, 15, 16)
    for k, (i, j) in enumerate(zip(starts, goals)):
        d = tokens[:, j] - tokens[:, i]
        ref = (d - d.mean(-1, keepdim=True)) / torch.sqrt(d.var(-1, unbiased=False, keepdim=True) + 1e-5)
        torch.testing.assert_close(t2[:, 10 + k], ref, atol=1e-5, rtol=1e-5)  # LayerNorm init: unit gain, no bias
        assert int(s2[10 + k]) == int(stream[i]) and int(time2[10 + k]) == 2
        torch.testing.assert_close(m2[:, 10 + k], mask[:, i] & mask[:, j])
    # the motion tokens make a time-reversed pair read differently even where start/goal embeddings could not
    vis, geo = tf(tokens, mask, time, stream, visual=True, num_geometric_streams=2)
    swapped = tokens.clone()
    for i, j in zip(starts, goals):
        swapped[:, [i, j]] = tokens[:, [j, i]]
    vis_r, geo_r = tf(swapped, mask, time, stream, visual=True, num_geometric_streams=2)
    assert not torch.allclose(vis, vis_r, atol=1e-4)
    plain = SpatioTemporalTransformer(dim=16, depth=1, num_heads=2, num_visual_queries=2, num_geometric_queries=2)
    assert plain.time_embed.shape[0] == 2 and plain.motion_norm is None  # the paper's encoder is untouched


# ----------------------------------------------------------------------------------------------------- decoders
def test_visual_decoder_starts_at_copy_baseline_and_masks_views():
    torch.manual_seed(0)
    dec = VisualDecoder(feature_dim=12, num_views=2, dim=16, depth=1, num_heads=2)
    start = torch.randn(3, 2, 5, 12)
    mask = torch.tensor([[True, False], [True, True], [False, False]])
    pred = dec(start, mask, torch.randn(3, 4, 16))
    torch.testing.assert_close(pred, start)  # zero-initialised residual head
    target = start + 0.5
    err = dec.error(pred, target, mask)
    expected = torch.where(mask, torch.full((3, 2), 0.25), torch.zeros(3, 2))
    torch.testing.assert_close(err, expected)
    dec_l1 = VisualDecoder(feature_dim=12, num_views=2, dim=16, depth=1, num_heads=2, loss="smooth_l1")
    big = dec_l1.error(start, start + 3.0, mask)  # |d| > beta = 1: |d| - 0.5
    torch.testing.assert_close(big, torch.where(mask, torch.full((3, 2), 2.5), torch.zeros(3, 2)))


def test_visual_decoder_film_puts_the_latent_on_every_patch():
    torch.manual_seed(0)
    start, mask = torch.randn(2, 1, 6, 12), torch.ones(2, 1, dtype=torch.bool)
    lat_a, lat_b = torch.randn(2, 4, 16), torch.randn(2, 4, 16)
    dec = VisualDecoder(feature_dim=12, num_views=1, dim=16, depth=1, num_heads=2, film=True, num_latent_tokens=4)
    torch.testing.assert_close(dec(start, mask, lat_a), start)  # still starts at the copy baseline
    torch.nn.init.normal_(dec.head[-1].weight, std=0.5)
    # with no blocks the patches cannot read the latent tokens: any latent dependence is the FiLM path's
    dec.blocks = torch.nn.ModuleList()
    torch.testing.assert_close(dec(start, mask, lat_a), dec(start, mask, lat_b))  # zero-initialised FiLM: identity
    torch.nn.init.normal_(dec.film[-1][-1].weight, std=0.5)
    assert not torch.allclose(dec(start, mask, lat_a), dec(start, mask, lat_b))
    # the FiLM input is LayerNorm(vec(latent)): a positive scale and a common shift of the latent change nothing
    torch.testing.assert_close(dec(start, mask, 5.0 * lat_a - 2.0), dec(start, mask, lat_a), atol=1e-4, rtol=1e-4)
    plain = VisualDecoder(feature_dim=12, num_views=1, dim=16, depth=1, num_heads=2)
    torch.nn.init.normal_(plain.head[-1].weight, std=0.5)
    plain.blocks = torch.nn.ModuleList()
    torch.testing.assert_close(plain(start, mask, lat_a), plain(start, mask, lat_b))  # no FiLM: no path
    with pytest.raises(ValueError, match="latent tokens"):
        dec(start, mask, torch.randn(2, 3, 16))


def test_point_decoders_shapes_and_initial_copy():
    torch.manual_seed(0)
    dec = PointOffsetDecoder(token_dim=8, num_tokens=3, latent_dim=16, num_latent_tokens=4, hidden=32)
    start = torch.randn(5, 64, 3)
    pred = dec(start, torch.randn(5, 3, 8), torch.randn(5, 4, 16), torch.tensor([0, 1, 0, 1, 0]))
    torch.testing.assert_close(pred, start)
    fold = FoldingDecoder(code_dim=24, num_points=100, hidden=16)
    assert fold(torch.randn(2, 24)).shape == (2, 100, 3)
    sphere = fibonacci_sphere(200, radius=2.0)
    torch.testing.assert_close(sphere.norm(dim=1), torch.full((200,), 2.0))
    assert abs(float(sphere.mean(0).norm())) < 0.05  # near-uniform: centroid near the centre
    assert math.isclose(float(sphere[:, 2].max()), 2.0 * (1 - 1 / 200), rel_tol=1e-5)


def _randomised_offsets(dec: PointOffsetDecoder) -> PointOffsetDecoder:
    """Give the zero-initialised output layer weights, so the prediction depends on the condition."""
    last = [m for m in dec.point_out.modules() if isinstance(m, torch.nn.Linear)][-1]
    torch.nn.init.normal_(last.weight, std=0.5)
    return dec


def test_point_decoder_without_start_tokens_ignores_them_and_latent_norm_is_scale_free():
    torch.manual_seed(0)
    start, lat, hand = torch.randn(3, 32, 3), torch.randn(3, 4, 16), torch.tensor([0, 1, 0])
    tok_a, tok_b = torch.randn(3, 3, 8), 10.0 * torch.randn(3, 3, 8)
    with_tokens = _randomised_offsets(PointOffsetDecoder(8, 3, 16, 4, hidden=32))
    assert not torch.allclose(with_tokens(start, tok_a, lat, hand), with_tokens(start, tok_b, lat, hand))
    dec = _randomised_offsets(PointOffsetDecoder(8, 3, 16, 4, hidden=32, use_start_tokens=False))
    torch.testing.assert_close(dec(start, tok_a, lat, hand), dec(start, tok_b, lat, hand))
    assert not torch.allclose(dec(start, tok_a, lat, hand), dec(start, tok_a, torch.randn(3, 4, 16), hand))
    # LayerNorm of the flattened latent: a positive scale and a common shift of the latent change nothing
    normed = _randomised_offsets(PointOffsetDecoder(8, 3, 16, 4, hidden=32, latent_norm=True))
    torch.testing.assert_close(normed(start, tok_a, 7.0 * lat + 3.0, hand), normed(start, tok_a, lat, hand),
                               atol=1e-4, rtol=1e-4)
    assert not torch.allclose(with_tokens(start, tok_a, 7.0 * lat + 3.0, hand), with_tokens(start, tok_a, lat, hand))
