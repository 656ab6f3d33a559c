"""The VLA without latent actions (`model/tokenizer=none`, App. C's baseline): the same model with the bridge
switched off — no bridge tokens in the prompt, no bridge heads (the parameter count falls by exactly theirs), no
bridge loss, no trainable embedding row — fitted by Lightning on data whose batches never build a stage-1 view, and
saved / loaded in the released layout."""

from __future__ import annotations

import math

import hydra
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.models.vla.model import IMAGE_TYPE  # noqa: E402
from gala_exp.models.vla.module import VLAModule  # noqa: E402
from gala_testing import compose_config  # noqa: E402

EMBEDDING = "model.backbone.eagle_model.language_model.embed_tokens.weight"


@pytest.fixture(scope="module")
def none_cfg(tmp_path_factory):
    return compose_config(["model=vla", "model/tokenizer=none"], tmp_path=tmp_path_factory.mktemp("vla_none"))


def _build(cfg, **kw) -> VLAModule:
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.model, **kw).eval()


def _count(m) -> int:
    return sum(p.numel() for p in m.parameters())


def test_no_bridge_heads_tokens_or_trainable_embedding_row(tiny_cfg, none_cfg, batch_factory, one_thread):
    gala, none = _build(tiny_cfg), _build(none_cfg)
    assert none.spec.num_tokens == 0 and none.bridge_targets is None and none.code_cache is None
    assert none.hparams["latent_actions"] is False and none.loss_weights == {"action": 1.0, "bridge": 0.0}
    # exactly the bridge heads fewer: per codebook LayerNorm (2D) + Linear D->D (D^2 + D) + Linear D->K (DK + K)
    D = gala.model.backbone.hidden_size
    heads = sum(2 * D + D * D + D + D * K + K for K in gala.spec.codebooks().values())
    assert _count(gala) - _count(none) == heads
    assert not any(n.startswith("model.bridge_ce_predictors.") for n, _ in none.named_parameters())
    trainable = {m: {n for n, p in m.named_parameters() if p.requires_grad} for m in (gala, none)}
    gone = trainable[gala] - trainable[none]
    assert EMBEDDING in gone and all(n == EMBEDDING or n.startswith("model.bridge_ce_predictors.") for n in gone)
    assert trainable[none] <= trainable[gala]
    # the prompt: GALA's rows end in its 8 bridge tokens; without them the rows are the same ids (left padding)
    batch = batch_factory(3, size=64)
    a, b = gala.backbone_inputs(batch), none.backbone_inputs(batch)
    assert "<|bridge_0|>" not in none.tokenizer.get_vocab()
    assert torch.equal(a["input_ids"][:, :-8], b["input_ids"])
    assert torch.equal(a["attention_mask"][:, :-8], b["attention_mask"])


def test_the_loss_is_the_action_loss_of_the_whole_sequence_as_context(none_cfg, batch_factory, one_thread):
    m = _build(none_cfg)
    batch = batch_factory(3, size=64, num_tokens=0)
    fixed = {"noise": torch.randn(3, 16, 128, generator=torch.Generator().manual_seed(1)),
             "t": torch.tensor([0.2, 0.5, 0.8])}
    terms = m.losses(batch, **fixed)
    assert set(terms) == {"action", "bridge", "action_entries", "loss"}  # no bridge accuracy reported as a 0
    assert terms["bridge"].item() == 0.0 and terms["loss"].item() == terms["action"].item()
    no_codes = {k: v for k, v in batch.items() if k != "code_targets"}  # a batch needs no codes at all
    assert m.losses(no_codes, **fixed)["loss"].item() == terms["loss"].item()
    # the reference: the backbone's every position (text + bridge-less prompt) and the typed image tokens as context
    inputs = m.backbone_inputs(batch)
    with torch.no_grad():
        out = m.model.backbone(inputs["input_ids"], inputs["attention_mask"], inputs["pixel_values"],
                               inputs["image_grid_thw"])
        image = out.image_embeds + m.model.image_type_embedding.weight[IMAGE_TYPE]
        context = torch.cat([out.hidden, image], dim=1)
        mask = torch.cat([out.attention_mask, out.image_mask], dim=1)
        want = m.model.action_head(context, m.model._state(batch["state"], batch["state_mask"]), batch["action"],
                                   batch["action_mask"], batch["embodiment_id"], context_mask=mask, **fixed)["loss"]
    assert terms["action"].item() == pytest.approx(want.item(), rel=1e-6)
    # the action loss reaches the LM; the embedding does not train
    m.zero_grad()
    terms["loss"].backward()
    assert m.model.backbone.eagle_model.language_model.layers[0].self_attn.q_proj.weight.grad.abs().sum() > 0
    assert m.model.embedding_weight.grad is None
    # samples without actions add nothing: a batch of them has an exact zero loss
    empty = m.losses(batch_factory(3, size=64, num_tokens=0, has_action=[False, False, False]), **fixed)
    assert empty["loss"].item() == 0.0


def test_a_tokenizer_with_latent_actions_off_is_refused(tiny_cfg):
    from hydra.errors import InstantiationException

    with pytest.raises(InstantiationException, match="takes no bridge, but model.stage1 is set"):
        hydra.utils.instantiate(tiny_cfg.model, latent_actions=False)  # tiny_cfg names gala.mini as stage1


def test_it_fits_without_a_stage1_view_and_round_trips_the_released_layout(none_cfg, batch_factory, tmp_path,
                                                                           one_thread):
    import pytorch_lightning as pl
    from test_vla_data import make_dm  # the RoboCasa-GR1-layout fixture dataset of the stage-2 data tests

    from gala_exp.synth.sample_datasets import make_gr1_v20

    gr1 = make_gr1_v20(tmp_path / "ds", episodes=4, length=40, image_hw=(64, 64))
    dm = make_dm(gr1)
    views = []
    dm.setup()
    build = dm._stage1_view
    dm._stage1_view = lambda batch: views.append(1) or build(batch)
    module = _build(none_cfg).train()
    trainer = pl.Trainer(max_steps=3, accelerator="cpu", logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp_path,
                         limit_val_batches=2, val_check_interval=3, num_sanity_val_steps=0)
    emb = module.model.embedding_weight.detach().clone()
    trainer.fit(module, datamodule=dm)
    assert not views  # no batch, training or validation, built the stage-1 view
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    assert math.isfinite(metrics["val/denoised_action_mse"]) and math.isfinite(metrics["val/loss"])
    assert not any("bridge_accuracy" in k or "bridge_majority" in k for k in metrics)
    assert torch.equal(module.model.embedding_weight.detach(), emb)
    # the released layout: config.json's bridge has no streams; loading it gives the VLA without latent actions
    module.eval()
    back = VLAModule.from_pretrained(module.save_pretrained(tmp_path / "ckpt"))
    assert back.spec.num_tokens == 0 and back.latent_actions is False
    batch = batch_factory(2, size=64, num_tokens=0)
    noise = torch.randn(2, 16, 128, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(back.predict_action(batch, noise=noise), module.predict_action(batch, noise=noise))
