"""experiment=stage1_paper is Table VI (App. E-a) exactly, for GALA and every ablation."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from gala_testing import compose_config

MODELS = ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"]
# The stage-1 recipe switches at the paper's values (App. E-a, Table VI; docs/design.md §8) or off:
# conf/recipe/stage1_paper.
PAPER_RECIPE = {
    "motion_tokens": False,               # the encoder reads start and goal tokens only
    "point_decoder_start_tokens": True,   # the point decoder reads the start cloud's tokens
    "point_decoder_latent_norm": False,   # no LayerNorm on the latent
    "cosine_codes": False,                # Euclidean VQ lookup
    "dead_code_threshold": 100,           # *reading* (not given); the codebook's own default
    "visual_entropy_weight": 0.0,         # plain VQ: no code-usage regulariser
    "geometric_entropy_weight": 0.0,      # plain VQ: no code-usage regulariser
    "visual_decoder_film": False,         # the latent enters the visual decoder by attention only
    "visual_encoder_frozen": False,       # conv_small trains (stage1_paper's DINOv2 is frozen by its file)
    "visual_encoder_channels": None,      # conv_small's own widths
}


@pytest.mark.parametrize("model", MODELS)
def test_stage1_paper_pins_table_vi(model, tmp_path):
    cfg = compose_config(["experiment=stage1_paper", f"model={model}"], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)
    m, t, d = cfg.model, cfg.trainer, cfg.data
    assert "anti_collapse" not in cfg  # the paper recipe: none of the mini corpus's CPU switches
    assert OmegaConf.to_container(cfg.recipe) == PAPER_RECIPE  # every stage-1 switch at the paper's value or off
    # optimiser and schedule
    assert m.optimizer._target_ == "torch.optim.AdamW"
    assert (m.optimizer.lr, m.optimizer.weight_decay) == (1e-4, 1e-2)
    assert (d.batch_size, t.devices, d.batch_size * t.devices) == (8, 8, 64)
    assert (t.precision, t.gradient_clip_val, t.max_steps) == ("bf16-mixed", 0.1, 35000)
    # latent, codebooks, losses
    assert m.latent_dim == 128
    if model != "gala_wo_pc":  # w/o PC has no geometric latent
        assert m.geometric_codebook.num_codes == 8 and m.geometric_codebook.commitment == 0.25
    assert (m.loss_weights.chamfer, m.loss_weights.forward, m.loss_weights.backward) == (1.0, 1.0, 1.0)
    assert m.loss_weights.commitment == 0.25
    assert d.num_points == m.num_points == 1024
    # augmentation
    a = d.augment
    assert (a.rot_deg, list(a.scale), a.trans) == (5.0, [0.97, 1.03], 0.01)
    if model == "opfa":  # a per-frame autoencoder: no visual latent, no transformer (App. B)
        assert m.visual_encoder is None and m.transformer is None and m.visual_codebook is None
        return
    assert (m.transformer.num_visual_queries, m.transformer.num_geometric_queries, m.transformer.dim) == (4, 4, 128)
    assert m.visual_codebook.num_codes == 16 and m.visual_codebook.commitment == 0.25
    assert m.transformer.motion_tokens is False and m.visual_codebook.cosine is False
    assert m.visual_encoder._target_.endswith("DINOv2") and m.visual_encoder.frozen
    assert list(d.image_size) == [224, 224]
