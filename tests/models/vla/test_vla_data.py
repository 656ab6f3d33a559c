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
