"""Negative controls for the stage-1 latent: the real `LatentActionModule` with its latent cut out of the
decoders (`latent_ablation="zeros"`: zeros instead of the codes; `"shuffled"`: another sample's codes, a fresh random
derangement per call) gives pred ≈ shuffled and FAILS `gala_exp.eval.collapse.collapse_checks`, while the same model
uncut, trained the same way on the same data, passes the geometric checks. So the checks detect an unused latent on
the real module, and a passing run means its latent is used.

Data: every step draws a fresh batch of 4 samples, each with the same start cloud and one of two opposite finger
motions (and a square moving right or left in its image), the sign drawn independently per sample. With iid signs
the codes of another sample say nothing about a sample's own motion, so the "shuffled" cut really removes the
information (a fixed two-sample batch would not: the decoder could learn to read the partner's code).
"""

from __future__ import annotations

from functools import partial

import pytest
import torch

from gala_testing import record_margin
from gala_exp.eval.collapse import collapse_checks
from gala_exp.models.components.decoders import VisualDecoder
from gala_exp.models.components.points import PointNetEncoder
from gala_exp.models.components.quantizer import VectorQuantizer
from gala_exp.models.components.transformer import SpatioTemporalTransformer
from gala_exp.models.components.visual import ConvSmall
from gala_exp.models.latent_action.module import LatentActionModule, random_derangement, shuffle_permutation

pytestmark = [pytest.mark.filterwarnings("ignore:.*reference is not registered on the model yet"),
              pytest.mark.usefixtures("one_thread")]

STEPS = 300
BATCH = 4


def _pairs(signs: list[int], N: int = 64, S: int = 16) -> dict:
    """One sample per sign: the same start cloud (N points), the x > 0 half moved by 0.6 * sign along y; the image's
    square moves right (+1) or left (-1). Shapes as the docs/design.md §3 batch: points (B, 2, 2, N, 3), image
    (B, 2, 1, 3, S, S) uint8."""
    base = torch.randn(N, 3, generator=torch.Generator().manual_seed(0)) * 0.5
    B = len(signs)
    points = torch.zeros(B, 2, 2, N, 3)
    img = torch.zeros(B, 2, 1, 3, S, S, dtype=torch.uint8)
    for b, sign in enumerate(signs):
        goal = base.clone()
        goal[goal[:, 0] > 0, 1] += 0.6 * sign
        points[b, 0], points[b, 1] = base, goal
        img[b, 0, 0, :, 6:10, 6:10] = 255
        img[b, 1, 0, :, 6:10, slice(10, 14) if sign > 0 else slice(2, 6)] = 255
    return {"image": img, "image_mask": torch.ones(B, 1, dtype=torch.bool), "points": points,
            "points_mask": torch.ones(B, 2, 2, dtype=torch.bool)}


def _model(ablation: str | None, seed: int) -> LatentActionModule:
    """GALA's module at test size with experiment=stage1's cosine codes and motion tokens (as the overfit test in
    test_latent_action.py)."""
    torch.manual_seed(seed)
    D = 64
    return LatentActionModule(
        "points_shared", visual_encoder=ConvSmall(32, (16, 32)), point_encoder=PointNetEncoder(64, (32, 64), 4),
        visual_codebook=VectorQuantizer(16, D, dead_code_threshold=50, cosine=True),
        geometric_codebook=VectorQuantizer(8, D, dead_code_threshold=50, cosine=True),
        transformer=SpatioTemporalTransformer(D, depth=1, num_heads=4, motion_tokens=True),
        visual_decoder=partial(VisualDecoder, depth=1), latent_dim=D, num_points=64,
        optimizer=partial(torch.optim.AdamW, lr=2e-3), visual_target_momentum=1.0, latent_ablation=ablation)


def _train_and_measure(ablation: str | None, seed: int) -> dict[str, float]:
    """STEPS steps on fresh iid batches, then the validation diagnostics on a balanced batch (signs alternating,
    so the diagnostic's cyclic shift borrows the opposite motion) as `collapse_checks` reads them."""
    model = _model(ablation, seed)
    opt = model.configure_optimizers()
    signs = torch.Generator().manual_seed(1000 + seed)
    for step in range(STEPS):
        batch = _pairs((torch.randint(0, 2, (BATCH,), generator=signs) * 2 - 1).tolist())
        loss = model.training_step(batch, step)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        tr = model.transition(_pairs([1, -1] * 4), update=False, backward=False)
        diag = model.geometry.diagnostics(model, tr, shuffle_permutation(None, tr.size))
    out = {f"val/{k}": float(v[m].mean()) for k, (v, m) in diag.items() if k.startswith("chamfer")}
    out["val/codebook/geometric/perplexity"] = float(tr.geometric.vq.stats["perplexity"])
    return out


def _assert_controls(seed: int, record=None) -> None:
    uncut = _train_and_measure(None, seed)
    record_margin(record, "uncut pred / min(copy, shuffled)", uncut["val/chamfer_pred"]
                  / min(uncut["val/chamfer_copy"], uncut["val/chamfer_shuffled"]), 0.95)
    # Two motions need two codes: a perplexity of exactly 2.0 (two codes used equally) is the expected floor, and in
    # float32 it can land a rounding below the checks' 2.0; so the floor here is 1.9 (still above one code's 1.0)
    record_margin(record, "uncut geometric perplexity", uncut["val/codebook/geometric/perplexity"], 1.9,
                  below=False)
    checks = collapse_checks(uncut, min_perplexity={"geometric": 1.9})
    assert all(c.passed for c in checks), (uncut, [str(c) for c in checks])
    # measured (seeds 0-2 x ATEN_CPU_CAPABILITY default/avx2, one thread, 300 steps): pred / min(copy, shuffled)
    # 0.006-0.009 (worst: seed 2 under the default kernel) against the checks' 0.95, pred 0.001-0.0015 vs copy 0.157
    # and shuffled ~0.39; geometric perplexity 2.0-4.5 against its floor 2.0 (the two motions take at least two codes).
    # The codes separate by step 100-200 (at lr 5e-3 they separated and merged again on seed 0 under the default kernel:
    # hence lr 2e-3 and 300 steps).
    for ablation in ("zeros", "shuffled"):
        cut = _train_and_measure(ablation, seed)
        checks = {c.name: c for c in collapse_checks(cut)}
        assert not checks["chamfer: pred < shuffled"].passed, (ablation, cut)
        pred, shuffled = cut["val/chamfer_pred"], cut["val/chamfer_shuffled"]
        # pred ≈ shuffled: "zeros" feeds both the same zeros (equal by construction); "shuffled" feeds both some
        # other sample's codes, which the decoder has learnt to ignore. Measured (same sweep): the two agree to 4
        # significant digits (pred 0.090-0.124, |pred / shuffled - 1| < 1e-4), 100x inside the 1% bound, and the
        # check "pred < shuffled" needs pred below 0.95 x shuffled.
        record_margin(record, f"{ablation}: |pred / shuffled - 1|", abs(pred / shuffled - 1.0), 0.01)
        assert abs(pred / shuffled - 1.0) < 0.01, (ablation, cut)


def test_cut_latent_fails_the_collapse_checks_and_the_uncut_model_passes(record_property):
    """Three models x 300 steps, ~10-15 s each on an idle core."""
    _assert_controls(seed=0, record=record_property)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_negative_controls_hold_for_other_seeds(seed, record_property):
    _assert_controls(seed, record=record_property)


def test_latent_ablation_is_a_switch_that_leaves_the_model_alone():
    """The cut adds nothing to the state_dict, rejects unknown values and OPFA (no transition latent), and the
    shuffled cut never hands a sample its own codes."""
    plain, cut = _model(None, 0), _model("shuffled", 0)
    assert plain.state_dict().keys() == cut.state_dict().keys()
    assert all(torch.equal(v, cut.state_dict()[k]) for k, v in plain.state_dict().items())
    q = torch.arange(2 * 5, dtype=torch.float32)[:, None].expand(-1, 3)  # (2 directions x 5 samples, 3)
    torch.manual_seed(0)
    for _ in range(20):
        rows = cut.decoder_latent(q, 5)[:, 0].long()
        assert (rows != torch.arange(10)).all() and (rows // 5 == torch.arange(10) // 5).all(), rows
        perm = random_derangement(5)
        assert sorted(perm.tolist()) == list(range(5)) and (perm != torch.arange(5)).all()
    assert torch.equal(_model("zeros", 0).decoder_latent(q, 5), torch.zeros_like(q))
    assert plain.decoder_latent(q, 5) is q
    with pytest.raises(ValueError, match="latent_ablation must be one of"):
        _model("noise", 0)
    with pytest.raises(ValueError, match="cuts a transition's latent"):
        LatentActionModule("opfa", point_encoder=PointNetEncoder(64, (32, 64), 8),
                           geometric_codebook=VectorQuantizer(8, 128), num_points=64, latent_ablation="zeros")
