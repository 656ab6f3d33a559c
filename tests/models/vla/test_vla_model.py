"""The stage-2 VLA (App. E-b, Table VII; docs/design.md §10): the released layout counted on the meta device, the
trainable set, the loss, and save / load in the released checkpoint layout."""

from __future__ import annotations

import json

import hydra
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.models.factory import StateDictMismatchError
from gala_exp.models.vla.bridge import BridgeSpec
from gala_exp.models.vla.model import GalaVLA, read_state_dir, write_state_dir
from gala_exp.models.vla.module import VLAModule
from gala_testing import compose_config

PAPER = ["model=vla", "model/backbone=qwen2_5_vl_3b", "model/action_head=released", "model.backbone.pretrained=false"]
RELEASED_PARAMS = 4_833_350_656  # 3,754,622,976 backbone + 1,078,721,536 action head + 6,144 image-type embedding
GALA_SPEC = BridgeSpec.from_list([{"name": "visual", "num_tokens": 4, "codebook_size": 16},
                                  {"name": "geometric", "num_tokens": 4, "codebook_size": 8}])


def test_the_paper_config_on_the_meta_device_has_the_released_count_and_names(tmp_path):
    cfg = compose_config(PAPER, tmp_path=tmp_path)
    with torch.device("meta"):
        backbone = hydra.utils.instantiate(cfg.model.backbone)(token_ids=None)  # Qwen's own token ids
        head = hydra.utils.instantiate(cfg.model.action_head)(backbone_embedding_dim=backbone.hidden_size)
        model = GalaVLA(backbone, head, GALA_SPEC, bridge_head="single")
    sd = model.state_dict()
    released = {k: v for k, v in sd.items() if not k.startswith("bridge_ce_predictors.")}
    assert sum(v.numel() for v in released.values()) == RELEASED_PARAMS
    count = {p: sum(v.numel() for k, v in released.items() if k.startswith(p))
             for p in ("backbone.eagle_model.visual.", "backbone.eagle_model.language_model.", "action_head.",
                       "image_type_embedding.")}
    assert count == {"backbone.eagle_model.visual.": 668_684_288,
                     "backbone.eagle_model.language_model.": 3_085_938_688,
                     "action_head.": 1_078_721_536, "image_type_embedding.": 6_144}
    keys = {p: sum(k.startswith(p) for k in released) for p in count}
    assert keys == {"backbone.eagle_model.visual.": 390, "backbone.eagle_model.language_model.": 434,
                    "action_head.": 314, "image_type_embedding.": 1}
    assert len(released) == 1139 and tuple(sd["image_type_embedding.weight"].shape) == (3, 2048)
    assert tuple(sd["backbone.eagle_model.language_model.embed_tokens.weight"].shape) == (151936, 2048)
    assert model.bridge_ce_predictors.heads["all"][3].out_features == 128  # the released single head


def test_exactly_the_table_vii_parameters_train(tiny_vla):
    names = dict(tiny_vla.named_parameters())
    trainable = {n for n, p in names.items() if p.requires_grad}
    prefixes = ("model.backbone.eagle_model.language_model.", "model.backbone.eagle_model.visual.merger.",
                "model.action_head.", "model.image_type_embedding.", "model.bridge_ce_predictors.")
    assert trainable == {n for n in names if n.startswith(prefixes)}
    frozen = set(names) - trainable
    assert frozen and all(n.startswith(("model.backbone.eagle_model.visual.patch_embed.",
                                        "model.backbone.eagle_model.visual.blocks.")) for n in frozen)
    assert "model.backbone.eagle_model.language_model.embed_tokens.weight" in trainable  # masked to bridge rows
    stage1 = tiny_vla.bridge_targets.stage1_model  # the frozen stage-1 tokenizer, no part of the VLA's weights
    assert not any(p.requires_grad for p in stage1.parameters()) and not stage1.training
    assert not any(p is q for p in stage1.parameters() for q in tiny_vla.parameters())


def test_loss_is_action_plus_a_tenth_of_bridge_and_the_action_loss_reaches_the_backbone(tiny_vla, batch_factory):
    m = tiny_vla
    batch = batch_factory(3)
    fixed = {"noise": torch.randn(3, 16, 128), "t": torch.tensor([0.2, 0.5, 0.8])}
    terms = m.losses(batch, **fixed)
    assert terms["loss"].item() == pytest.approx(terms["action"].item() + 0.1 * terms["bridge"].item(), rel=1e-6)
    m.halve_loss = True  # the released code's (1.0 L_act + 0.1 L_bridge) / 2
    assert m.losses(batch, **fixed)["loss"].item() == pytest.approx(terms["loss"].item() / 2, rel=1e-5)
    m.halve_loss = False
    m.zero_grad()
    terms["action"].backward(retain_graph=True)  # the action loss alone
    bb = m.model.backbone.eagle_model
    assert bb.language_model.layers[0].self_attn.q_proj.weight.grad.abs().sum() > 0  # not detached (Table VII)
    assert bb.visual.merger.mlp[0].weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in bb.visual.blocks.parameters())
    # the bridge tokens come last and the LM is causal: the action loss never reaches their rows, the bridge loss does
    emb = bb.language_model.embed_tokens.weight
    m.model.mask_frozen_embedding_grad()  # what VLAModule.on_before_optimizer_step does before every step
    assert emb.grad.abs().sum() == 0
    m.zero_grad()
    terms["bridge"].backward()
    start, end = m.model.bridge_rows
    assert bool((emb.grad[start:end].abs().sum(1) > 0).all())
    m.model.mask_frozen_embedding_grad()  # what VLAModule.on_before_optimizer_step does before every step
    assert emb.grad[:start].abs().sum() == 0 and bool((emb.grad[start:end].abs().sum(1) > 0).all())


def test_samples_without_actions_add_the_bridge_loss_only(tiny_vla, batch_factory):
    m = tiny_vla
    fixed = {"noise": torch.randn(3, 16, 128), "t": torch.tensor([0.2, 0.5, 0.8])}
    batch = batch_factory(3, has_action=[True, False, True])
    dirty = dict(batch, action=batch["action"].clone())
    dirty["action"][1] = float("nan")  # a sample without actions may carry anything there
    masked = dict(batch, action_mask=batch["action_mask"].clone(), has_action=torch.ones(3, dtype=torch.bool))
    masked["action_mask"][1] = False
    a, b, c = (m.losses(x, **fixed) for x in (batch, dirty, masked))
    assert torch.isfinite(b["loss"])
    assert a["action"].item() == pytest.approx(b["action"].item()) == pytest.approx(c["action"].item())
    assert int(a["action_entries"]) == 2 * 16 * 29
    none = m.losses(batch_factory(3, has_action=[False, False, False]), **fixed)
    assert none["action"].item() == 0.0
    assert none["loss"].item() == pytest.approx(0.1 * none["bridge"].item())
    m.zero_grad()
    none["loss"].backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in m.model.action_head.parameters())


def test_code_targets_come_from_the_stage1_tokenizer_when_the_batch_has_none(tiny_vla, batch_factory):
    from gala_exp.zoo import fingerprint as fp
    from gala_exp.zoo.store import fingerprint_path

    stage1_batch = fp.load_file(fingerprint_path("gala.mini").read_bytes())[0]
    batch = batch_factory(4)
    del batch["code_targets"]
    batch["stage1"] = stage1_batch
    want = tiny_vla.bridge_targets.stage1_model.tokenize(stage1_batch)
    assert torch.equal(tiny_vla.code_targets(batch), torch.cat([want["visual"], want["geometric"]], 1))
    del batch["stage1"]
    with pytest.raises(KeyError, match="code_targets"):
        tiny_vla.losses(batch)


def test_bridge_config_mismatch_and_bad_batches_are_clear_errors(tiny_cfg, batch_factory, one_thread):
    node = tiny_cfg.model
    with pytest.raises(Exception, match="names streams.*N = 4.*N = 8"):
        hydra.utils.instantiate(node, bridge_streams=[{"name": "visual", "num_tokens": 4, "codebook_size": 16}])
    with pytest.raises(Exception, match="needs a stage-1 tokenizer"):
        hydra.utils.instantiate(node, stage1=None)
    built = hydra.utils.instantiate(node, stage1=None, bridge_streams=GALA_SPEC.to_list())  # targets from batches
    assert built.spec == GALA_SPEC and built.bridge_targets is None
    with pytest.raises(ValueError, match="code_targets must be"):
        built.losses(dict(batch_factory(2), code_targets=torch.zeros(2, 7, dtype=torch.long)))
    with pytest.raises(KeyError, match="'language'"):
        built.losses({k: v for k, v in batch_factory(2).items() if k != "language"})


def test_save_and_load_pretrained_round_trip_in_the_released_layout(tiny_vla, batch_factory, tmp_path):
    m = tiny_vla
    m.model.metadata = {"gr1_fourier": {"statistics": {"action": {"mean": [0.0] * 29, "std": [1.0] * 29}}}}
    root = m.save_pretrained(tmp_path / "ckpt", max_shard_size=2 * 1024 ** 2)
    cfg = json.loads((root / "config.json").read_text())
    assert cfg["model_type"] == "gala" and {"bridge_cfg", "backbone_cfg", "action_head_cfg"} <= set(cfg)
    assert cfg["bridge_cfg"]["num_tokens"] == 8
    index = json.loads((root / "model.safetensors.index.json").read_text())
    shards = sorted(set(index["weight_map"].values()))
    assert len(shards) > 1 and shards[0] == f"model-00001-of-{len(shards):05d}.safetensors"
    assert not any(k.startswith("bridge_ce_predictors.") for k in index["weight_map"])  # as released
    assert json.loads((root / "experiment_cfg" / "metadata.json").read_text()) == m.model.metadata

    loaded = GalaVLA.load_pretrained(root)
    assert loaded.metadata == m.model.metadata and loaded.bridge == m.spec
    batch = batch_factory(2)
    inputs = m.backbone_inputs(batch)
    kw = {"state": batch["state"], "state_mask": batch["state_mask"], "embodiment_id": batch["embodiment_id"]}
    a1 = m.model.get_action(inputs, generator=torch.Generator().manual_seed(7), **kw)
    a2 = loaded.get_action(inputs, generator=torch.Generator().manual_seed(7), **kw)
    assert torch.equal(a1, a2)
    ref = {k: v for k, v in m.model.state_dict().items() if not k.startswith("bridge_ce_predictors.")}
    got = loaded.state_dict()
    assert all(torch.equal(v, got[k]) for k, v in ref.items())
    # with the bridge heads: everything is restored
    root2 = m.model.save_pretrained(tmp_path / "with_heads", include_bridge_heads=True)
    full = GalaVLA.load_pretrained(root2)
    assert all(torch.equal(v, full.state_dict()[k]) for k, v in m.model.state_dict().items())


def test_loading_is_strict_except_for_the_bridge_heads(tiny_vla, tmp_path):
    root = tiny_vla.model.save_pretrained(tmp_path / "ckpt")
    state = read_state_dir(root)

    def rewrite(s):
        write_state_dir(root, s, max_shard_size=5 * 1024 ** 3)

    rewrite({**state, "bridge_ce_predictors.extra.weight": torch.zeros(2)})  # allowed: bridge heads only
    GalaVLA.load_pretrained(root)
    rewrite({**state, "action_head.extra": torch.zeros(2)})
    with pytest.raises(StateDictMismatchError, match=r"1 unexpected key\(s\) \[action_head.extra\]"):
        GalaVLA.load_pretrained(root)
    rewrite({k: v for k, v in state.items() if k != "image_type_embedding.weight"})
    with pytest.raises(StateDictMismatchError, match=r"missing key\(s\) \[image_type_embedding.weight\]"):
        GalaVLA.load_pretrained(root)
    rewrite({**state, "image_type_embedding.weight": torch.zeros(2, 128)})
    with pytest.raises(StateDictMismatchError, match="image_type_embedding.weight: weights \\(2, 128\\)"):
        GalaVLA.load_pretrained(root)
    cfg = json.loads((root / "config.json").read_text())
    (root / "config.json").write_text(json.dumps({**cfg, "model_type": "gr00t"}))
    with pytest.raises(ValueError, match="model_type 'gr00t'"):
        GalaVLA.load_pretrained(root)


def test_a_lightning_fit_runs_two_steps(tiny_vla, batch_factory, tmp_path):
    import pytorch_lightning as pl

    batches = [batch_factory(2, seed=s) for s in range(2)]
    loader = torch.utils.data.DataLoader(batches, batch_size=None)
    trainer = pl.Trainer(max_steps=2, accelerator="cpu", logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp_path)
    before = tiny_vla.model.action_head.model.proj_out_2.weight.detach().clone()
    trainer.fit(tiny_vla, train_dataloaders=loader)
    assert trainer.global_step == 2
    assert not torch.equal(tiny_vla.model.action_head.model.proj_out_2.weight, before)
    assert isinstance(tiny_vla, VLAModule)
