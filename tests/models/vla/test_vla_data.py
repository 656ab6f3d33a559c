"""Stage 2 end to end on data: the stage-2 datamodule over a RoboCasa-GR1-layout dataset (the real meta schema of
tests/artifacts/reference) feeds the tiny VLA with the real frozen `gala.mini` tokenizer; Lightning fits and validates,
the normaliser reaches the model's metadata and the checkpoint, and the validation reports the denoised action error
beside its baselines and the bridge accuracy beside majority and chance."""

from __future__ import annotations

import math

import hydra
import numpy as np
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.synth.sample_datasets import make_gr1_v20  # noqa: E402

from gala_exp.data.datamodule import GalaDataModule  # noqa: E402
from gala_testing import compose_config  # noqa: E402

ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]


@pytest.fixture(scope="module")
def gr1(tmp_path_factory):
    return make_gr1_v20(tmp_path_factory.mktemp("vla_gr1") / "ds", episodes=4, length=40, image_hw=(64, 64))


def make_dm(gr1, **kw):
    src = {"gr1": {"embodiment": "gr1_fourier", "root": str(gr1.root), "cameras": {"ego_view": 0},
                   "state_groups": ORDER, "action_groups": ORDER}}
    args = dict(stage="stage2", image_size=(64, 64), num_views=1, num_points=256, batch_size=4, num_workers=0,
                state_dim=29, action_dim=29, goal_offset_s=0.4, val_fraction=0.25, min_val_episodes=1,
                augment=None, seed=0, stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}})
    args.update(kw)
    return GalaDataModule(src, **args)


def test_the_stage2_batch_carries_vla_inputs_and_the_tokenizer_view(gr1):
    dm = make_dm(gr1)
    dm.setup()
    raw = next(iter(dm.train_dataloader()))
    b = dm.make_geometry(raw, train=True)
    assert b["image"].shape == (4, 224, 224, 3) and b["image"].dtype == torch.uint8 and b["action"].shape == (4, 16, 128)
    assert b["stage1"]["image"].shape == (4, 2, 2, 3, 96, 96) and not b["stage1"]["image_mask"][:, 1].any()
    assert b["stage1"]["points"].shape[-2:] == (256, 3)
    meta = dm.stage2_metadata()["gr1_fourier"]
    assert meta["embodiment_id"] == 24 and [k for k, _ in meta["state_keys"]] == ORDER
    # the copy-the-state baseline is the current state, normalised like the actions
    norm = dm.stage2_batcher.normalizer
    now = norm.denormalize(b["copy_action"])[:, 0]
    m = b["action_mask"][:, 0, :29]
    assert torch.allclose(now[m], raw["state"][:, :29][m].float(), atol=1e-4)
    # a restored normaliser is used as is (a resumed run or a checkpoint's statistics)
    dm2 = make_dm(gr1)
    dm2.setup()
    meta_all = dm.stage2_metadata()
    meta_all["gr1_fourier"]["action"]["mean"]["waist"] = [9.0, 9.0, 9.0]
    dm2.load_stage2_metadata(meta_all)
    assert np.allclose(dm2.stage2_metadata()["gr1_fourier"]["action"]["mean"]["waist"], 9.0)


def test_the_tiny_vla_fits_and_validates_on_it(gr1, tmp_path, one_thread):
    import pytorch_lightning as pl

    cfg = compose_config(["model=vla"], tmp_path=tmp_path)
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    dm = make_dm(gr1)
    trainer = pl.Trainer(max_steps=3, accelerator="cpu", logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp_path,
                         limit_val_batches=2, val_check_interval=3, num_sanity_val_steps=0)
    trainer.fit(module, datamodule=dm)
    m = {k: float(v) for k, v in trainer.callback_metrics.items()}
    for k in ("val/loss", "val/denoised_action_mse", "val/baseline_mean_action_mse", "val/baseline_copy_state_mse",
              "val/bridge_accuracy", "val/bridge_majority_accuracy", "val/bridge_chance_accuracy"):
        assert k in m and math.isfinite(m[k]), k
    # chance: 4 visual tokens of K=16 and 4 geometric of K=8 (GALA), weighted by the valid codes
    assert 1 / 16 <= m["val/bridge_chance_accuracy"] <= 1 / 8
    assert m["val/bridge_majority_accuracy"] >= m["val/bridge_chance_accuracy"]
    assert module.model.metadata["gr1_fourier"]["embodiment_id"] == 24
    ckpt = tmp_path / "x.ckpt"
    trainer.save_checkpoint(ckpt)
    state = torch.load(ckpt, weights_only=False)
    assert state["vla_metadata"]["gr1_fourier"]["action"] == dm.stage2_metadata()["gr1_fourier"]["action"]


def test_stage2_never_augments_the_tokenizers_clouds(gr1):
    """App. E-b: no stage-1 point-cloud augmentation in stage 2: a configured PairAugment changes nothing in the
    training batches' stage-1 view (same seed, same draws)."""
    from gala_exp.geometry.augment import PairAugment

    plain, aug = make_dm(gr1), make_dm(gr1, augment=PairAugment(rot_deg=30.0, trans=0.2))
    points = []
    for dm in (plain, aug):
        dm.setup()
        torch.manual_seed(0)
        raw = next(iter(dm.train_dataloader()))
        points.append(dm.make_geometry(raw, train=True)["stage1"]["points"])
    torch.testing.assert_close(points[0], points[1], rtol=0, atol=0)


class _Counting:
    """The frozen tokenizer's targets, counting the batches it encodes."""

    def __init__(self, targets):
        self.targets, self.models, self.calls = targets, targets.models, 0

    def to(self, device):
        return self

    def __call__(self, batch):
        self.calls += 1
        return self.targets(batch)


def test_the_code_cache_computes_each_pairs_codes_once_per_tokenizer(gr1, tmp_path, one_thread):
    from gala_exp.models.vla.bridge import code_targets
    from gala_exp.models.vla.code_cache import CodeCache, tokenizer_digest

    cfg = compose_config(["model=vla"], tmp_path=tmp_path)
    module = hydra.utils.instantiate(cfg.model, code_cache=str(tmp_path / "codes"))
    dm = make_dm(gr1)
    dm.setup()
    raw = next(iter(dm.train_dataloader()))
    b1 = dm.make_geometry(raw, train=True)
    b2 = dm.make_geometry(raw, train=True)  # the same pairs, another resampling draw of the robot clouds
    counting = module.bridge_targets = _Counting(module.bridge_targets)
    bt = counting.targets
    first = module.code_targets(b1)
    assert torch.equal(first, code_targets(b1["stage1"], bt.stage1_model, bt.visual_model, bt.spec))
    assert counting.calls == 1
    assert torch.equal(module.code_targets(b1), first) and torch.equal(module.code_targets(b2), first)
    assert counting.calls == 1 and module.code_cache.hits == 8 and module.code_cache.misses == 4
    # with the cache's lookup (what VLAModule.on_fit_start hands the datamodule), cached pairs skip the stage-1
    # view altogether and carry the same codes; a batch with an uncached pair still builds it
    views = []
    build = dm._stage1_view
    dm._stage1_view = lambda batch: views.append(1) or build(batch)
    dm.code_lookup = module.code_cache.lookup
    b3 = dm.make_geometry(raw, train=True)
    assert "stage1" not in b3 and not views and torch.equal(b3["code_targets"], first)
    assert torch.equal(module.code_targets(b3), first) and counting.calls == 1
    fresh = next(iter(dm.val_dataloader()))
    assert "stage1" in dm.make_geometry(fresh, train=False) and views == [1]
    dm.code_lookup, dm._stage1_view = None, build
    path = module.code_cache.save()
    assert path.name == module.code_cache.digest[:16] + ".pt"
    # a new run with the same tokenizer reads the file; another tokenizer has another digest, so another file
    again = CodeCache(module.code_cache.digest, module.spec.num_tokens, tmp_path / "codes")
    assert len(again) == 4 and torch.equal(again(b1["stage1"], lambda _: 1 / 0), first)
    other = [m for m in bt.models]
    with torch.no_grad():
        next(other[0].parameters()).view(-1)[0] += 1e-3
    assert tokenizer_digest(other) != module.code_cache.digest
    with pytest.raises(ValueError, match="belongs to tokenizer"):
        CodeCache(module.code_cache.digest, module.spec.num_tokens + 1, tmp_path / "codes")


def test_prefilling_the_code_cache_covers_every_training_pair_with_the_tokenizers_codes(gr1, tmp_path, one_thread):
    """One pass before training computes each training pair's codes once — exactly the tokenizer's codes of the
    stage-1 view the pass built (checked by encoding each recorded view directly) — after which every training
    batch skips the stage-1 view; a second pass computes nothing."""
    from gala_exp.models.vla.bridge import code_targets

    cfg = compose_config(["model=vla"], tmp_path=tmp_path)
    module = hydra.utils.instantiate(cfg.model, code_cache=str(tmp_path / "codes"))
    dm = make_dm(gr1)
    dm.setup()
    bt = module.bridge_targets
    pairs = sum(len(ix) for ix in dm.indices["train"])
    seen = []
    geometry = dm.make_geometry
    dm.make_geometry = lambda raw, **kw: seen.append(geometry(raw, **kw)["stage1"]) or {"stage1": seen[-1]}
    assert module.prefill_code_cache(dm, progress=False) == pairs == len(module.code_cache)
    dm.make_geometry = geometry
    assert sum(len(v["episode"]) for v in seen) == pairs and module.code_cache.path.is_file()
    for view in seen:  # every stream exactly: the cache holds what the tokenizer says of the view it was given
        direct = code_targets(view, bt.stage1_model, bt.visual_model, bt.spec)
        assert torch.equal(module.code_cache.lookup(view), direct.long())
    assert module.prefill_code_cache(dm, progress=False) == 0
    dm.code_lookup = module.code_cache.lookup
    views = []
    build = dm._stage1_view
    dm._stage1_view = lambda batch: views.append(1) or build(batch)
    it = iter(dm.train_dataloader())
    for _ in range(3):
        raw = next(it)
        b = dm.make_geometry(raw, train=True)
        assert "stage1" not in b
        dm.code_lookup = None
        fresh = dm.make_geometry(raw, train=True)
        dm.code_lookup = module.code_cache.lookup
        # on a fresh view of the same pairs the image streams' codes are the cached ones exactly (the geometric
        # streams' depend on the robot clouds' resampling draw, another one here)
        direct = code_targets(fresh["stage1"], bt.stage1_model, bt.visual_model, bt.spec)
        assert b["code_targets"].shape == direct.shape
        for name, sl in bt.spec.slices().items():
            if name.startswith("visual"):
                assert torch.equal(b["code_targets"][:, sl], direct[:, sl].long()), name
    assert len(views) == 3  # only the three direct encodings built a stage-1 view
    dm._stage1_view = build


def test_the_privileged_control_appends_the_environment_state(tmp_path):
    import pyarrow.parquet as pq

    from gala_exp.processors.stage2 import encode_state

    ds = make_gr1_v20(tmp_path / "ds", episodes=4, length=40, image_hw=(64, 64), environment_state=True)
    dm = make_dm(ds, privileged_key="observation.environment_state", state_dim=35)
    dm.setup()
    raw = next(iter(dm.train_dataloader()))
    import json

    groups = json.loads((ds.root / "meta" / "modality.json").read_text())["state"]
    cols = np.concatenate([np.arange(groups[g]["start"], groups[g]["end"]) for g in ORDER])
    for i in range(raw["state"].shape[0]):  # against the parquet, read with pyarrow alone
        e, t = int(raw["episode"][i]), int(raw["frame"][i])
        table = pq.read_table(ds.root / "data" / "chunk-000" / f"episode_{e:06d}.parquet")
        env = np.asarray(table.column("observation.environment_state").to_pylist()[t], dtype=np.float64)
        state = np.asarray(table.column("observation.state").to_pylist()[t], dtype=np.float64)
        np.testing.assert_allclose(raw["state"][i, 29:35].numpy(), env, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(raw["state"][i, :29].numpy(), state[cols], rtol=1e-6, atol=1e-6)
        assert raw["state_mask"][i, :35].all() and not raw["state_mask"][i, 35:].any()
    keys = dm.stage2_metadata()["gr1_fourier"]["state_keys"]
    assert keys == [[k, d] for k, d in [("right_arm", 7), ("right_hand", 6), ("left_arm", 7), ("left_hand", 6),
                                        ("waist", 3), ("environment", 6)]]
    b = dm.make_geometry(raw, train=True)
    want, _ = encode_state(raw["state"], raw["state_mask"], [tuple(k) for k in keys])
    assert torch.equal(b["state"], want)
    torch.testing.assert_close(b["state"][:, 58:64], torch.sin(raw["state"][:, 29:35].double()).float())
    # without the option the state is the 29 joints, as before
    plain = make_dm(ds)
    plain.setup()
    assert [k for k, _ in plain.stage2_metadata()["gr1_fourier"]["state_keys"]] == ORDER
    # a dataset without the feature: one clear error naming it
    with pytest.raises(KeyError, match="privileged_key"):
        make_dm(gr1_plain := make_gr1_v20(tmp_path / "plain", episodes=2, length=40, image_hw=(64, 64)),
                privileged_key="observation.environment_state", state_dim=35).setup()
    del gr1_plain


def test_the_metadata_carries_the_frame_transform(gr1):
    dm = make_dm(gr1, stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2},
                              "video": {"size": 112}})
    dm.setup()
    raw = next(iter(dm.train_dataloader()))
    assert dm.make_geometry(raw, train=True)["image"].shape[1:3] == (112, 112)
    video = dm.stage2_metadata()["gr1_fourier"]["video"]
    assert video["size"] == 112 and video["crop_scale"] == 0.95


def test_relative_chunks_are_offsets_from_the_current_joints(gr1):
    """data.stage2.relative_actions: the normaliser is fitted on every (t, i) offset action[t+i] - state[t]
    (checked against numpy over the parquet), and a batch's chunk de-normalised plus its state is the raw chunk."""
    import json

    import pyarrow.parquet as pq

    dm = make_dm(gr1, stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}, "relative_actions": True})
    dm.setup()
    meta = dm.stage2_metadata()["gr1_fourier"]
    assert meta["relative_actions"] is True
    groups = json.loads((gr1.root / "meta" / "modality.json").read_text())
    scols = np.concatenate([np.arange(groups["state"][g]["start"], groups["state"][g]["end"]) for g in ORDER])
    acols = np.concatenate([np.arange(groups["action"][g]["start"], groups["action"][g]["end"]) for g in ORDER])
    offsets = []
    for e in dm.splits[dm.sources[0].name]["train"].tolist():
        table = pq.read_table(gr1.root / "data" / "chunk-000" / f"episode_{e:06d}.parquet")
        st = np.asarray(table.column("observation.state").to_pylist())[:, scols]
        ac = np.asarray(table.column("action").to_pylist())[:, acols]
        n = len(st)
        offsets += [ac[t + i] - st[t] for t in range(n) for i in range(16) if t + i < n]
    offsets = np.stack(offsets)
    norm = dm.stage2_batcher.normalizer
    np.testing.assert_allclose(np.concatenate([norm.mean[k] for k in ORDER]), offsets.mean(0), atol=1e-9)
    np.testing.assert_allclose(np.concatenate([norm.std[k] for k in ORDER]), offsets.std(0), atol=1e-9)
    raw = next(iter(dm.train_dataloader()))
    b = dm.make_geometry(raw, train=True)
    back = norm.denormalize(b["action"]).double() + raw["state"][:, None, :29].double()
    m = b["action_mask"][..., :29]
    torch.testing.assert_close(back[m], raw["action"][..., :29].double()[m], atol=1e-5, rtol=0)
    # the hold-still baseline is a zero offset
    torch.testing.assert_close(norm.denormalize(b["copy_action"])[m], torch.zeros(int(m.sum())), atol=1e-5,
                               rtol=0)
    # a checkpoint's absolute statistics cannot be reused for relative chunks
    abs_dm = make_dm(gr1)
    abs_dm.setup()
    dm2 = make_dm(gr1, stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}, "relative_actions": True})
    dm2.setup()
    dm2.load_stage2_metadata(abs_dm.stage2_metadata())
    with pytest.raises(ValueError, match="relative"):
        dm2.make_geometry(raw, train=False)
