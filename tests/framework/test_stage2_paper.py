"""experiment=stage2_paper carries every Table VII value (App. E-b), read from the composed config, and
experiment=stage2 is the same model family at CPU size."""

from __future__ import annotations

import pytest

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
    assert m.stage1._target_ and cfg.data.stage == "stage2"  # the frozen stage-1 tokenizer ("bridge visual module")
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
