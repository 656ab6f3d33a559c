"""experiment=stage2_paper carries every Table VII value (App. E-b), read from the composed config, and
experiment=stage2 is the same model family at CPU size."""

from __future__ import annotations

import pytest
import torch

from gala_testing import compose_config


def test_table_vii(tmp_path):
    cfg = compose_config(["experiment=stage2_paper"], tmp_path=tmp_path)
    m, t, st = cfg.model, cfg.trainer, cfg.stage
    assert m.loss_weights.action == 1.0 and m.loss_weights.bridge == 0.1  # action / bridge loss weights
    assert m.optimizer.lr == pytest.approx(5e-5)  # learning rate
    assert cfg.data.batch_size == 32 and t.devices == 8 and t.accumulate_grad_batches == 1  # per GPU, GPUs, accum.
    assert st.effective_batch_size == 256 == cfg.data.batch_size * t.devices * t.accumulate_grad_batches
    assert t.max_steps == 20000 and t.strategy == "fsdp"  # training steps; FSDP (activation checkpointing off)
    assert m.backbone.attn_implementation == "flash_attention_2"
    assert m.backbone.tune_llm and m.backbone.tune_projector and not m.backbone.tune_visual  # LLM, projector; ViT
    assert not m.tune_all_llm_embedding  # only the bridge embedding rows train ("tune bridge embedding": yes)
    assert cfg.data.stage == "stage2"  # the frozen stage-1 tokenizer ("bridge visual module"): a checkpoint, required
    assert m.stage1._target_ == "gala_exp.sources.load_stage1" and m.stage1.expect_steps == 35000  # Table VII
    assert set(m.stage1) == {"_target_", "source", "expect_steps"}  # no zoo entry's keys left over
    assert m.backbone.text.num_hidden_layers == 36 and m.action_head.num_layers == 16
    assert cfg.data.action_horizon == 16  # absolute action chunks


def test_the_cpu_experiment_is_the_same_family(tmp_path):
    cfg = compose_config(["experiment=stage2"], tmp_path=tmp_path)
    assert cfg.model._target_.endswith("VLAModule") and cfg.stage.name == "stage2" and cfg.data.stage == "stage2"
    assert cfg.model.loss_weights.action == 1.0 and cfg.model.loss_weights.bridge == 0.1


def test_the_multi_embodiment_rule_doubles_batch_and_steps(tmp_path):
    """Table VII: with more than one embodiment the per-device batch and the steps double; the rest stays."""
    one = compose_config(["experiment=stage2_paper"], tmp_path=tmp_path / "one")
    multi = compose_config(["experiment=stage2_paper_multi"], tmp_path=tmp_path / "multi")
    assert multi.stage.multi_embodiment and not one.stage.multi_embodiment
    assert multi.data.batch_size == 2 * one.data.batch_size == 64
    assert multi.trainer.max_steps == 2 * one.trainer.max_steps == 40000
    assert multi.stage.effective_batch_size == multi.data.batch_size * multi.trainer.devices == 512
    assert multi.model.optimizer.lr == one.model.optimizer.lr and multi.trainer.strategy == one.trainer.strategy


def _stage1_checkpoint(tmp_path, steps: int):
    """A stage-1 run directory as experiment=stage1 writes one: .hydra/config.yaml and a Lightning-format
    checkpoint (state_dict, global_step) of the CPU-size GALA model."""
    from omegaconf import OmegaConf

    from gala_exp.models.factory import instantiate_model

    run = tmp_path / f"stage1_{steps}"
    cfg = compose_config(["experiment=stage1", "model=gala"], tmp_path=run)
    (run / ".hydra").mkdir(parents=True)
    OmegaConf.save(cfg, run / ".hydra" / "config.yaml")
    torch.manual_seed(0)
    model = instantiate_model(cfg.model)
    ckpt = run / "checkpoints" / f"step{steps:07d}.ckpt"
    ckpt.parent.mkdir()
    torch.save({"state_dict": model.state_dict(), "global_step": steps}, ckpt)
    return ckpt


@pytest.fixture(scope="module")
def stage1_ckpts(tmp_path_factory):
    root = tmp_path_factory.mktemp("stage1")
    return {steps: _stage1_checkpoint(root, steps) for steps in (35000, 1000)}


@pytest.mark.parametrize("experiment", ["stage2_paper", "stage2_paper_multi"])
def test_the_paper_module_builds_from_a_stage1_checkpoint_on_the_meta_device(tmp_path, stage1_ckpts, experiment):
    """The whole paper module (Qwen2.5-VL-3B layout, released DiT head, the stage-1 tokenizer from a checkpoint)
    is instantiated from the experiment's own model node, as the fit task does, on the meta device."""
    from gala_exp.models.factory import instantiate_model
    from gala_exp.models.vla.module import VLAModule

    cfg = compose_config([f"experiment={experiment}", "model.backbone.pretrained=false",
                          f"model.stage1.source={stage1_ckpts[35000]}"], tmp_path=tmp_path)
    with torch.device("meta"):
        module = instantiate_model(cfg.model)
    assert isinstance(module, VLAModule)
    released = sum(p.numel() for n, p in module.model.named_parameters() if not n.startswith("bridge_ce_predictors."))
    assert released == 4_833_350_656  # docs/design.md §10: the released layout's count
    assert {p.dtype for p in module.parameters()} == {torch.float32}  # fp32 masters
    assert [(s.name, s.num_tokens, s.codebook_size) for s in module.spec.streams] == [("visual", 4, 16),
                                                                                     ("geometric", 4, 8)]
    stage1 = module.bridge_targets.stage1_model
    assert stage1.geometry.name == "points_shared" and not any(p.requires_grad for p in stage1.parameters())
    assert module.model.bridge_rows is not None and not module.model.tune_all_llm_embedding


def test_the_paper_config_names_the_missing_stage1_checkpoint(tmp_path):
    from omegaconf.errors import MissingMandatoryValue

    from gala_exp.models.factory import instantiate_model

    cfg = compose_config(["experiment=stage2_paper", "model.backbone.pretrained=false"], tmp_path=tmp_path)
    with pytest.raises(MissingMandatoryValue, match=r"model\.stage1\.source"), torch.device("meta"):
        instantiate_model(cfg.model)


def test_a_tokenizer_of_another_step_count_is_refused(tmp_path, stage1_ckpts, caplog):
    from gala_exp.sources import load_stage1

    with pytest.raises(ValueError, match=r"1000 steps.*35000-step.*model\.stage1\.expect_steps=null"):
        load_stage1(str(stage1_ckpts[1000]), expect_steps=35000)
    assert load_stage1(str(stage1_ckpts[1000]), expect_steps=None) is not None  # waived
    assert load_stage1(str(stage1_ckpts[35000]), expect_steps=35000) is not None
    # a zoo card records its steps: gala.mini is the 1,000-step CPU tokenizer
    with pytest.raises(ValueError, match="1000 steps"):
        load_stage1("zoo:gala.mini", expect_steps=35000)
    # a checkpoint without global_step: a warning, not a refusal
    bare = tmp_path / "run" / "checkpoints" / "bare.ckpt"
    bare.parent.mkdir(parents=True)
    state = torch.load(stage1_ckpts[1000], weights_only=False)
    torch.save({"state_dict": state["state_dict"]}, bare)
    (tmp_path / "run" / ".hydra").mkdir()
    (tmp_path / "run" / ".hydra" / "config.yaml").write_text(
        (stage1_ckpts[1000].parents[1] / ".hydra" / "config.yaml").read_text())
    with caplog.at_level("WARNING", logger="gala_exp.sources"):
        load_stage1(str(bare), expect_steps=35000)
    assert "does not record its training steps" in caplog.text
