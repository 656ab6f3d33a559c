"""LatentActionModule: the five configs (GALA and its four ablations) on contract batches (docs/design.md §3)."""

from __future__ import annotations

import copy
import math
from functools import partial
from pathlib import Path

import hydra
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException

from gala_testing import compose_config, record_margin
from gala_exp.models.components.decoders import VisualDecoder
from gala_exp.models.components.points import PointNetEncoder
from gala_exp.models.components.quantizer import VectorQuantizer
from gala_exp.models.components.transformer import SpatioTemporalTransformer
from gala_exp.models.components.visual import ConvSmall, DINOv2
from gala_exp.models.latent_action.module import LatentActionModule, shuffle_permutation
from gala_exp.synth.batches import contract_batch as make_batch
from gala_exp.synth.batches import gripper_slots

CONF = Path(__file__).resolve().parents[2] / "conf"
VARIANTS = ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"]
DATA = {"num_views": 1, "num_points": 256, "num_keypoints": 21, "native_dim": 24, "num_embodiments": 3}
GEOMETRIC_INPUT = {"gala": "points", "opfa": "points", "metis": "keypoints_in_start", "native_kinematics": "native"}
MASK_OF = {"points": "points_mask", "keypoints_in_start": "keypoints_mask", "native": "native_mask"}
# METIS' inputs under its default keypoint_frame="start" (conf/model/geometry/hand_motion.yaml)
KP, SLOTS = "keypoints_in_start", "keypoints_in_start_slot_mask"
# Steps are called directly here, outside a Trainer, where Lightning warns that self.log has nowhere to go.
# Small models run single-threaded (the `one_thread` fixture in tests/conftest.py).
pytestmark = [pytest.mark.filterwarnings("ignore:.*reference is not registered on the model yet"),
              pytest.mark.usefixtures("one_thread")]


def _compose_standalone(overrides: list[str], tmp_path: Path):
    """Compose conf/model + conf/stage through a minimal primary config that puts conf/ on the search path."""
    primary = tmp_path / "primary"
    primary.mkdir(exist_ok=True)
    data = ", ".join(f"{k}: {v}" for k, v in DATA.items())
    (primary / "config.yaml").write_text(
        "defaults:\n  - _self_\n  - model: gala\n  - stage: stage1\n"
        f"hydra:\n  searchpath:\n    - file://{CONF}\ndata: {{{data}}}\n"
    )
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(config_dir=str(primary), version_base="1.3"):
            return compose(config_name="config", overrides=overrides)
    finally:
        GlobalHydra.instance().clear()


def compose_model_cfg(name: str, tmp_path: Path, overrides=()):
    """The composed config for model=<name>: the real conf/config.yaml when it composes, with data sizes forced."""
    ov = [f"model={name}", *overrides]
    if (CONF / "config.yaml").exists():
        from gala_testing import compose_config

        try:
            return compose_config([*ov, *(f"++data.{k}={v}" for k, v in DATA.items())], tmp_path=tmp_path)
        except ConfigCompositionException:
            pass  # the entry config is not complete yet (e.g. conf/data/ still empty): compose ours alone
    return _compose_standalone(ov, tmp_path)


def build(name: str, tmp_path: Path, overrides=()) -> LatentActionModule:
    torch.manual_seed(0)
    return hydra.utils.instantiate(compose_model_cfg(name, tmp_path, overrides).model)


# ------------------------------------------------------------------------------------------------ configs
def test_model_configs_share_one_schema_and_carry_table_vi(tmp_path):
    cfgs = {name: compose_model_cfg(name, tmp_path) for name in VARIANTS}
    keys = {name: set(cfg.model.keys()) for name, cfg in cfgs.items()}
    assert all(k == keys["gala"] for k in keys.values()), keys
    m, s = cfgs["gala"].model, cfgs["gala"].stage
    assert (m.transformer.num_visual_queries, m.transformer.num_geometric_queries, m.latent_dim) == (4, 4, 128)
    assert (m.visual_codebook.num_codes, m.geometric_codebook.num_codes) == (16, 8)
    assert m.visual_codebook.commitment == m.geometric_codebook.commitment == 0.25
    assert cfgs["opfa"].model.geometric_codebook.num_codes == 8
    assert s.optimizer._target_ == "torch.optim.AdamW"
    assert (s.optimizer.lr, s.optimizer.weight_decay) == (1e-4, 1e-2)
    lw = s.loss_weights
    assert (lw.chamfer, lw.forward, lw.backward, lw.commitment) == (1.0, 1.0, 1.0, 0.25)
    assert (s.augment.rot_deg, list(s.augment.scale), s.augment.trans) == (5.0, [0.97, 1.03], 0.01)
    assert (s.batch_size, s.num_gpus, s.effective_batch_size) == (8, 8, 64)
    assert (s.precision, s.gradient_clip_val, s.max_steps) == ("bf16-mixed", 0.1, 35000)
    # the data sizes come in through interpolations
    assert (m.num_points, m.num_views) == (DATA["num_points"], DATA["num_views"])


def test_encoder_swaps_compose(tmp_path):
    cfg = compose_model_cfg("gala", tmp_path, ["encoder/points@model.point_encoder=point_transformer",
                                                "encoder/visual@model.visual_encoder=dinov2"])
    assert cfg.model.point_encoder._target_.endswith("PointTransformerEncoder")
    assert cfg.model.visual_encoder._target_.endswith("DINOv2") and cfg.model.visual_encoder.frozen


def test_stage1_recipe_freezes_a_five_stage_conv_small_and_others_keep_the_default(tmp_path):
    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    def encoder(overrides):
        cfg = compose_config(overrides, tmp_path=tmp_path)
        OmegaConf.resolve(cfg)  # what train / the zoo cards do: every interpolation must resolve
        return instantiate(cfg.model.visual_encoder)

    mini = encoder(["experiment=stage1"])
    assert mini.frozen and mini.stride == 32 and not any(p.requires_grad for p in mini.parameters())
    # 96x96 images -> a 3x3 token grid per view
    assert mini(torch.zeros(2, 3, 96, 96, dtype=torch.uint8)).shape == (2, 9, 128)
    plain = encoder(["experiment=eval"])  # no anti_collapse node: the encoder config's own defaults
    assert not plain.frozen and plain.stride == 16
    assert plain(torch.zeros(1, 3, 96, 96, dtype=torch.uint8)).shape == (1, 36, 128)


# ------------------------------------------------------------------------------------------------ contract
def _expected_encode_shapes(name: str, B: int) -> dict[str, tuple[int, ...]]:
    vis = {"visual": (B, 4, 128), "visual_indices": (B, 4), "visual_mask": (B,)}
    if name == "gala":
        return {**vis, "geometric": (B, 4, 128), "geometric_indices": (B, 4), "geometric_mask": (B,)}
    if name == "gala_wo_pc":
        return vis
    if name == "opfa":
        return {"geometric": (B, 2, 2, 1024), "geometric_indices": (B, 2, 2, 8), "geometric_mask": (B, 2, 2)}
    per_hand = {f"{h}{s}": shape for h in ("left", "right")
                for s, shape in (("", (B, 4, 128)), ("_indices", (B, 4)), ("_mask", (B,)))}
    return {**vis, **per_hand, "geometric": (B, 2, 4, 128), "geometric_indices": (B, 2, 4),
            "geometric_mask": (B, 2)}


@pytest.mark.parametrize("name", VARIANTS)
def test_contract_batch_trains_encodes_and_draws(name, tmp_path):
    model = build(name, tmp_path)
    batch = make_batch()
    loss = model.training_step(batch, 0)
    assert loss.ndim == 0 and torch.isfinite(loss)
    loss.backward()
    grads = [p.grad for p in model.parameters() if p.requires_grad]
    assert any(g is not None and g.abs().sum() > 0 for g in grads)

    before = {k: v.clone() for k, v in model.state_dict().items()}
    enc = model.encode(batch)
    assert {k: tuple(v.shape) for k, v in enc.items()} == _expected_encode_shapes(name, 4)
    for k, v in model.state_dict().items():  # encoding never updates codebooks or usage counters
        assert torch.equal(v, before[k]), k
    spec = model.latent_spec()
    assert all(tuple(enc[k].shape[1:]) == shape for k, shape in spec.items())
    tokens = model.tokenize(batch)
    assert set(tokens) == ({"geometric"} if name == "opfa" else {"visual"} | ({"geometric"} if name != "gala_wo_pc"
                                                                              else set()))
    if "visual" in enc:  # sample 3 has no image: zero embedding, index -1
        assert not enc["visual_mask"][3] and (enc["visual_indices"][3] == -1).all()
        assert torch.equal(enc["visual"][3], torch.zeros(4, 128))
    if name == "gala":  # every sample has some hand valid in both frames, except none here
        assert enc["geometric_mask"].tolist() == [True, True, True, True]
    if name in ("metis", "native_kinematics"):  # per-hand streams: left of sample 2, right of 1 and 3 missing
        assert enc["left_mask"].tolist() == [True, True, False, True]
        assert enc["right_mask"].tolist() == [True, False, True, False]
        assert torch.equal(enc["left"][2], torch.zeros(4, 128))
    if name == "opfa":
        assert torch.equal(enc["geometric_mask"], batch["points_mask"])
        assert (enc["geometric_indices"][~batch["points_mask"]] == -1).all()

    fig = model.reconstruction_figure(batch, num_samples=2)
    path = tmp_path / f"{name}.png"
    fig.savefig(path)
    assert path.stat().st_size > 1000
    # start | goal | prediction per valid hand; sample 1's right hand (no start) is one "not present" panel, except
    # for OPFA, whose goal-only pair keeps goal and reconstruction; w/o PC: a note, no geometry to draw
    assert len(fig.axes) == {"gala_wo_pc": 0, "opfa": 12}.get(name, 10)


@pytest.mark.parametrize("name", ["gala", "opfa", "metis", "native_kinematics"])
def test_invalid_hands_contribute_nothing(name, tmp_path):
    """Zero gradient into invalid hands' inputs, and whatever they hold (NaN included) changes no loss or gradient."""
    key = GEOMETRIC_INPUT[name]
    model = build(name, tmp_path)
    batch = make_batch()
    invalid = ~batch[MASK_OF[key]]

    def run(values):
        m = copy.deepcopy(model)
        torch.manual_seed(1)  # codebook initialisation draws from the valid latents
        x = values.clone().requires_grad_(True)
        loss = m.training_step({**batch, key: x}, 0)
        loss.backward()
        return loss.detach(), x.grad, {n: p.grad for n, p in m.named_parameters() if p.grad is not None}

    loss, xgrad, pgrad = run(batch[key])
    assert torch.equal(xgrad[invalid], torch.zeros_like(xgrad[invalid]))
    assert xgrad[~invalid].abs().sum() > 0
    poisoned = batch[key].clone()
    poisoned[invalid] = float("nan")
    poisoned[tuple(invalid.nonzero()[0])] = 1e6  # and one slot with huge finite values
    loss2, xgrad2, pgrad2 = run(poisoned)
    assert torch.equal(loss2, loss)
    assert torch.equal(xgrad2, xgrad)
    assert pgrad2.keys() == pgrad.keys()
    for n in pgrad:
        torch.testing.assert_close(pgrad2[n], pgrad[n], rtol=0, atol=0, msg=n)


def test_non_finite_loss_raises_naming_term_and_step(tmp_path, monkeypatch):
    model = build("gala", tmp_path)
    batch = make_batch()
    points = batch["points"].clone()
    points[0, 0, 0, 0, 0] = float("nan")  # a valid hand
    with pytest.raises(FloatingPointError, match=r"forward/chamfer.*global step 0"):
        model.training_step({**batch, "points": points}, 0)

    visual_only = build("gala_wo_pc", tmp_path)
    monkeypatch.setattr(visual_only.visual_decoder, "error",
                        lambda pred, target, mask: torch.full(mask.shape, float("inf")))
    with pytest.raises(FloatingPointError, match=r"forward/visual.*backward/visual"):
        visual_only.training_step(make_batch(), 0)


@pytest.mark.parametrize("name", ["gala", "opfa"])
def test_bf16_autocast_trains_and_encodes_in_float32(name, tmp_path):
    """The paper trains in bf16-mixed: distances, codes and Chamfer stay float32 inside, embeddings come out float32."""
    model = build(name, tmp_path)
    batch = make_batch()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        loss = model.training_step(batch, 0)
        enc = model.encode(batch)
    assert loss.dtype == torch.float32 and torch.isfinite(loss)
    loss.backward()
    assert all(v.dtype == torch.float32 for k, v in enc.items() if k in ("visual", "geometric"))


# ------------------------------------------------------------------------------------------------ learning
def _moving_pair(N=64, S=32):
    """Two samples with the same start and opposite goals, in the images and in both hands' clouds."""
    base = torch.randn(N, 3, generator=torch.Generator().manual_seed(0)) * 0.5
    points = torch.zeros(2, 2, 2, N, 3)
    img = torch.zeros(2, 2, 1, 3, S, S, dtype=torch.uint8)
    for b, shift in enumerate((0.6, -0.6)):
        goal = base.clone()
        goal[goal[:, 0] > 0, 1] += shift  # half the "fingers" move up or down
        points[b, 0], points[b, 1] = base, goal
        img[b, 0, 0, :, 12:20, 12:20] = 255
        cols = slice(20, 28) if shift > 0 else slice(4, 12)  # the square moves right or left
        img[b, 1, 0, :, 12:20, cols] = 255
    return {"image": img, "image_mask": torch.ones(2, 1, dtype=torch.bool),
            "points": points, "points_mask": torch.ones(2, 2, 2, dtype=torch.bool)}


def _small_model(geometry: str, lr: float, visual_target_momentum: float | None = 1.0, *, cosine: bool = False,
                 motion_tokens: bool = False, seed: int = 0) -> LatentActionModule:
    torch.manual_seed(seed)
    D = 64
    points = geometry == "points_shared"
    return LatentActionModule(
        geometry,
        visual_encoder=ConvSmall(32, (16, 32)), point_encoder=PointNetEncoder(64, (32, 64), 4) if points else None,
        visual_codebook=VectorQuantizer(16, D, dead_code_threshold=50, cosine=cosine),
        geometric_codebook=VectorQuantizer(8, D, dead_code_threshold=50, cosine=cosine) if points else None,
        transformer=SpatioTemporalTransformer(D, depth=1, num_heads=4, motion_tokens=motion_tokens),
        visual_decoder=partial(VisualDecoder, depth=1), latent_dim=D, num_points=64,
        optimizer=partial(torch.optim.AdamW, lr=lr), visual_target_momentum=visual_target_momentum,
    )


def _train_until(model, batch, done, max_steps: int) -> dict[str, float]:
    """Train on one fixed batch, checking the collapse diagnostics every 50 steps; stop once ``done(d)``."""
    opt = model.configure_optimizers()

    def diagnostics():
        model.eval()
        tr = model.transition(batch, update=False, backward=False)
        d = model.geometry.diagnostics(model, tr, shuffle_permutation(None, tr.size))
        model.train()
        return {k: float(v[m].mean()) for k, (v, m) in d.items()}

    for step in range(max_steps):
        loss = model.training_step(batch, step)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 50 == 49 and done(d := diagnostics()):
            return d
    return diagnostics()


def test_overfit_two_samples_geometric_latent_carries_the_motion(record_property):
    """Only the latent can tell the two samples apart (same start cloud, opposite finger motion): beating the
    copy-the-start baseline and the shuffled-code decoder by 10x proves the codes carry each sample's motion.

    With experiment=stage1's cosine codes and motion tokens, and judged after a fixed 300 steps (not at the first
    check that happens to pass). With the paper's Euclidean lookup and no motion tokens the two samples' codes
    separate and then merge again on some CPUs and seeds (measured here: ratio 0.11 at step 150, 1.0 from step 200
    on), the knife's edge that failed on a fresh machine."""
    _assert_geometric_overfit(seed=0, record=record_property)


def _assert_geometric_overfit(seed: int, record=None) -> None:
    d = _train_until(_small_model("points_shared", lr=5e-3, cosine=True, motion_tokens=True, seed=seed),
                     _moving_pair(S=16), lambda d: False, max_steps=300)
    # measured, seeds 0-4 x ATEN_CPU_CAPABILITY default/avx2, one thread: pred / min(copy, shuffled) at step 300 is
    # 0.006-0.010 (worst: seed 3 under avx2, whose codes separated only at step 200), 10x inside the bound
    ratio = d["chamfer_pred"] / min(d["chamfer_copy"], d["chamfer_shuffled"])
    record_margin(record, "pred / min(copy, shuffled)", ratio, 0.1)
    assert ratio < 0.1, d


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_overfit_geometric_latent_holds_for_other_seeds(seed, record_property):
    """The default suite's seed is not a lucky one: the same margin on four more initialisations."""
    _assert_geometric_overfit(seed, record=record_property)


@pytest.mark.slow
def test_overfit_two_samples_visual_latent_carries_the_motion_and_targets_do_not_collapse():
    """The visual branch on a square moving right or left. With targets from the trainable encoder itself the
    features collapse (the copy baseline shrinks to nothing); with the frozen initial copy they cannot, and the
    visual latent ends up carrying the motion. ~30 s."""
    batch = _moving_pair(S=32)

    def separated(d):
        return d["visual_pred"] < 0.1 * min(d["visual_copy"], d["visual_shuffled"])

    d = _train_until(_small_model("none", lr=3e-3, visual_target_momentum=1.0), batch, separated, max_steps=1000)
    assert separated(d), d  # measured: separated by step 400 (pred 0.002, copy 0.083, shuffled 0.12)

    model = _small_model("none", lr=3e-3, visual_target_momentum=None)
    first = _train_until(model, batch, lambda d: True, max_steps=50)
    later = _train_until(model, batch, lambda d: False, max_steps=300)
    assert later["visual_copy"] < 0.2 * first["visual_copy"], (first, later)  # collapse, as documented


# ------------------------------------------------------------------------------------------------ Lightning
@pytest.mark.parametrize("name", ["gala", "opfa"])
def test_lightning_fit_logs_diagnostics_and_checkpoints_strictly(name, tmp_path):
    import pytorch_lightning as pl
    from pytorch_lightning.loggers import CSVLogger

    model = build(name, tmp_path, ["model.transformer.depth=1"] if name == "gala" else [])
    batches = [make_batch(seed=s) for s in range(2)]
    loader = torch.utils.data.DataLoader(batches, batch_size=None)
    trainer = pl.Trainer(max_steps=2, limit_val_batches=1, num_sanity_val_steps=0, logger=CSVLogger(tmp_path),
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         accelerator="cpu", devices=1)
    trainer.fit(model, loader, loader)
    logged = set(trainer.logged_metrics)
    expected = {"val/chamfer_pred", "val/chamfer_copy", "val/chamfer_shuffled", "val/loss",
                "val/codebook/geometric/perplexity", "val/codebook/geometric/dead_codes"}
    if name == "gala":
        expected |= {"val/visual_pred", "val/visual_copy", "val/visual_shuffled", "val/forward/chamfer",
                     "val/backward/visual", "val/codebook/visual/used_codes"}
    assert expected <= logged, expected - logged
    assert all(math.isfinite(float(trainer.logged_metrics[k])) for k in expected)

    ckpt = tmp_path / "model.ckpt"
    trainer.save_checkpoint(ckpt)
    fresh = build(name, tmp_path, ["model.transformer.depth=1"] if name == "gala" else [])
    state = torch.load(ckpt, map_location="cpu", weights_only=True)["state_dict"]
    fresh.load_state_dict(state, strict=True)
    model.eval(), fresh.eval()
    for k, v in model.encode(batches[0]).items():
        assert torch.equal(fresh.encode(batches[0])[k], v), k


# ------------------------------------------------------------------------------------------------ wiring
def test_frozen_dinov2_stays_out_of_the_optimiser(tmp_path):
    torch.manual_seed(0)
    dino = DINOv2("vits14", random_init=True, embed_dim=32, depth=1, num_heads=2, img_size=28)
    model = LatentActionModule(
        "none", visual_encoder=dino, visual_codebook=VectorQuantizer(16, 128),
        transformer=SpatioTemporalTransformer(128, depth=1), visual_decoder=partial(VisualDecoder, depth=1),
        optimizer=partial(torch.optim.AdamW, lr=1e-4, weight_decay=1e-2), visual_target_momentum=1.0,
    )
    assert model.visual_target_encoder is None  # a frozen encoder is its own stop-gradient target
    opt = model.configure_optimizers()
    in_opt = {id(p) for group in opt.param_groups for p in group["params"]}
    assert not in_opt & {id(p) for p in dino.parameters()}
    assert in_opt == {id(p) for p in model.parameters() if p.requires_grad}
    assert opt.defaults["lr"] == 1e-4 and opt.defaults["weight_decay"] == 1e-2
    batch = make_batch(H=28, W=28)
    assert torch.isfinite(model.training_step(batch, 0))


def test_backward_weight_zero_skips_the_reversed_pair(tmp_path, monkeypatch):
    model = build("gala", tmp_path, ["stage.loss_weights.backward=0.0"])
    seen: list[str] = []
    monkeypatch.setattr(model, "log_dict", lambda d, **kw: seen.extend(d))
    model.training_step(make_batch(), 0)
    assert any(k.startswith("train/forward/") for k in seen)
    assert not any(k.startswith("train/backward/") for k in seen)


def test_bad_configurations_and_batches_fail_clearly(tmp_path):
    kw = {"visual_codebook": VectorQuantizer(16, 128), "transformer": SpatioTemporalTransformer(128, depth=1),
          "visual_decoder": partial(VisualDecoder, depth=1)}
    with pytest.raises(ValueError, match="per-frame autoencoder"):
        LatentActionModule("opfa", visual_encoder=ConvSmall(), point_encoder=PointNetEncoder(),
                           geometric_codebook=VectorQuantizer(8, 128), **kw)
    with pytest.raises(ValueError, match="unknown loss weight"):
        LatentActionModule("none", visual_encoder=ConvSmall(), loss_weights={"chamfr": 1.0}, **kw)
    with pytest.raises(ValueError, match="commitment"):
        LatentActionModule("none", visual_encoder=ConvSmall(), loss_weights={"commitment": 0.5}, **kw)
    with pytest.raises(ValueError, match="point_encoder"):
        LatentActionModule("points_shared", visual_encoder=ConvSmall(), geometric_codebook=VectorQuantizer(8, 128),
                           **kw)
    model = build("gala", tmp_path)
    batch = make_batch(V=2)
    with pytest.raises(ValueError, match="num_views"):
        model.training_step(batch, 0)
    batch = make_batch()
    del batch["points"]
    with pytest.raises(KeyError, match="points"):
        model.training_step(batch, 0)


def test_every_variant_implements_the_hooks_the_module_calls():
    """The module has no per-variant code: each variant answers every hook itself (no base-class NotImplemented)."""
    from gala_exp.models.latent_action.geometry_variants import GEOMETRY_VARIANTS, GeometryVariant

    hooks = ("check_components", "run", "losses", "diagnostics", "embeddings", "latent_spec", "figure_data")
    for name, cls in GEOMETRY_VARIANTS.items():
        for hook in hooks:
            owner = next(k for k in cls.__mro__ if hook in vars(k))
            assert owner is not GeometryVariant, (name, hook)


def test_shuffle_permutation_borrows_from_another_episode_brute_force():
    g = torch.tensor([4, 4, 4, 7, 7, 9, 9, 9, 9])
    perm = shuffle_permutation(g, 9)
    B = 9
    for i in range(B):  # brute force: the first j after i (cyclically) from another group
        j = next((i + o) % B for o in range(1, B) if g[(i + o) % B] != g[i])
        assert int(perm[i]) == j
    same = shuffle_permutation(torch.zeros(5, dtype=torch.long), 5)  # one group: cyclic shift, still no fixed point
    assert same.tolist() == [1, 2, 3, 4, 0]
    assert shuffle_permutation(None, 3).tolist() == [1, 2, 0]


# ------------------------------------------------------------------------------------------------ METIS slot masks
def _metis_outputs(model, batch):
    """(loss, the geometric latent (B, 2, Q, D), the decoded goal keypoints (B, 2, K, 3), the error (B, 2))."""
    m = copy.deepcopy(model)
    torch.manual_seed(1)  # codebook initialisation draws from the valid latents
    loss = m.training_step(batch, 0).detach()
    m.eval()
    with torch.no_grad():
        enc = m.encode(batch)["geometric"]
        tr = m.transition(batch, update=False, backward=False)
    return loss, enc, tr.geometric.pred, tr.geometric.err


def test_metis_empty_keypoint_slots_change_neither_loss_nor_latent_nor_prediction(tmp_path):
    """Whatever an empty slot holds (huge values, NaN) changes no loss, latent or decoded keypoint."""
    model = build("metis", tmp_path)
    batch = make_batch()
    empty = batch["keypoints_mask"][..., None] & ~batch[SLOTS]  # slots of valid hands, empty
    assert empty.any()
    ref = _metis_outputs(model, batch)
    for poison in (1e3, float("nan")):
        kp = batch[KP].clone()
        kp[empty] = poison
        got = _metis_outputs(model, {**batch, KP: kp})
        for a, b, what in zip(ref, got, ("loss", "latent", "prediction", "error")):
            torch.testing.assert_close(b, a, rtol=0, atol=0, msg=what)


def test_metis_empty_keypoint_slots_are_not_attended(tmp_path):
    """The tokens of empty slots are masked out of the attention: with every hand a gripper, changing what those
    tokens are (their slot embeddings) changes neither the latent nor the loss."""
    model = build("metis", tmp_path)
    batch = make_batch()
    batch[SLOTS] &= gripper_slots(batch[KP].shape[3])
    batch[KP] = torch.where(batch[SLOTS][..., None], batch[KP], torch.zeros(()))
    ref = _metis_outputs(model, batch)
    other = copy.deepcopy(model)
    with torch.no_grad():
        other.geometry.keypoint_embed[~gripper_slots(batch[KP].shape[3])] += 5.0
    got = _metis_outputs(other, batch)
    for a, b, what in zip(ref[:2], got[:2], ("loss", "latent")):
        torch.testing.assert_close(b, a, rtol=0, atol=0, msg=what)


def test_metis_keypoint_error_is_the_mean_over_valid_slots_brute_force(tmp_path):
    """Per hand: the squared error averaged over xyz and the goal's valid slots; the loss term: the mean of that
    over the hands valid in both frames (a brute-force loop, independent of the model's masking code)."""
    model = build("metis", tmp_path)
    model.eval()
    batch = make_batch()
    with torch.no_grad():
        tr = model.transition(batch, update=False, backward=False)
        _, terms, _ = model.geometry.losses(model, tr)
    pred, err = tr.geometric.pred, tr.geometric.err
    kp, slots, hand = batch[KP], batch[SLOTS], batch["keypoints_mask"]
    B, _, H, K, _ = kp.shape
    per_hand, valid_errs = torch.zeros(B, H), []
    for b in range(B):
        for h in range(H):
            if not (hand[b, 0, h] and hand[b, 1, h]):
                continue
            sq = [sum(float(pred[b, h, k, c] - kp[b, 1, h, k, c]) ** 2 for c in range(3)) / 3
                  for k in range(K) if slots[b, 1, h, k]]
            per_hand[b, h] = sum(sq) / len(sq)
            valid_errs.append(per_hand[b, h])
    torch.testing.assert_close(err.float(), per_hand, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(terms["forward/keypoints"].float(), torch.stack(valid_errs).mean(), rtol=1e-5,
                               atol=1e-6)


def test_metis_reads_the_start_frame_keypoints_and_own_frame_on_request(tmp_path):
    """keypoint_frame="start" (default) decodes keypoints_in_start, whose goal wrist slot carries the wrist motion;
    "own" reads the own-frame keypoints; anything else, or a missing key, fails clearly."""
    batch = make_batch()
    start = build("metis", tmp_path)
    own = build("metis", tmp_path, ["++model.geometry.keypoint_frame=own"])
    assert (start.geometry.keypoint_frame, own.geometry.keypoint_frame) == ("start", "own")
    for model, key in ((start, KP), (own, "keypoints")):
        with torch.no_grad():
            frames = model.geometry.frames(batch, None)
        torch.testing.assert_close(frames.data["keypoints"], batch[key])
        no_key = {k: v for k, v in batch.items() if k != key}
        with pytest.raises(KeyError, match=key):
            model.training_step(no_key, 0)
    assert not torch.equal(batch[KP][:, 1], batch["keypoints"][:, 1])  # the two readings differ at the goal
    bad = {**batch, SLOTS: batch[SLOTS][..., :3]}
    with pytest.raises(ValueError, match=SLOTS):
        start.training_step(bad, 0)
    from gala_exp.models.latent_action.geometry_variants import GeometrySizes, HandMotionGeometry

    with pytest.raises(ValueError, match="keypoint_frame"):
        HandMotionGeometry(GeometrySizes(dim=128, num_queries=4), keypoint_frame="goal")
