# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish model=opfa trainer.enable_progress_bar=false
card_version: 2
name: opfa.mini
description: Stage-1 opfa latent action model trained on the embedded mini corpus (CPU recipe)
arch: opfa
tag: mini
config:
  overrides: [experiment=zoo_publish, model=opfa, trainer.enable_progress_bar=false]
  resolved:
    point_encoder:
      _target_: gala_exp.models.components.points.PointNetEncoder
      out_dim: 128
      num_tokens: 8
      hidden: [64, 128, 256]
      pooling: max
      num_heads: 4
    geometric_codebook:
      _target_: gala_exp.models.components.quantizer.VectorQuantizer
      num_codes: 8
      dim: 128
      commitment: 0.25
      dead_code_threshold: 20
      restart: true
      ema: false
      ema_decay: 0.99
      init_from_data: true
      lookup_dim: null
      cosine: true
      entropy_weight: 0.0
      entropy_temperature: 0.1
    _target_: gala_exp.models.latent_action.module.LatentActionModule
    latent_dim: 128
    visual_target_momentum: null
    visual_encoder: null
    visual_codebook: null
    transformer: null
    visual_decoder: null
    geometry:
      _target_: gala_exp.models.latent_action.geometry_variants.OPFAGeometry
      _partial_: true
      hidden: 128
      chunk_size: 256
    num_views: 2
    num_points: 256
    num_keypoints: 11
    native_dim: 12
    num_embodiments: 6
    optimizer:
      _target_: torch.optim.AdamW
      _partial_: true
      lr: 0.001
      weight_decay: 0.01
    scheduler: null
    loss_weights:
      forward: 1.0
      backward: 1.0
      chamfer: 1.0
      visual: 1.0
      keypoints: 1.0
      native: 1.0
      vq: 1.0
      commitment: 0.25
    figure_samples: 3
weights:
  file: opfa.mini.safetensors
  sha256: 226a162540ee95a0751db67a6520472aa3a1928a9e7c9f51d5473c04b3169695
  size: 2632401
  format: safetensors
fingerprint:
  file: opfa.mini.fingerprint.safetensors
  sha256: abc767e01ced493d22bb405f5b75960d2dc360041b5ed1947971d7d31117cab1
  size: 695880
  rtol: 0.0001
  atol: 1.0e-06
  samples: 4
  code_version: a32ec65547cea074385cf3557c01df9c32c8c65e
data:
  dataset: mini
  seed: 42
  steps: 1000
  overrides: []
  contract:
    corpus: mini
    corpus_version: '1'
    corpus_seed: 0
    corpus_scale: default
    sources: [human, robotiq, gr1, inspire]
    embodiments: [human_hand, robotiq_2f85, gr1_fourier, inspire, panda_gripper, xhand]
    image_size: [96, 96]
    num_views: 2
    num_points: 256
    num_keypoints: 11
    native_dim: 12
    point_scale: 10.0
    pair_frame: own
    axis_convention: null
    goal_offset_s: 0.8
    frames: [start, goal]
code_version: 482836e70b91284708607cf7e20a47be55e18173-dirty
metrics:
- name: loss
  value: 0.017334286123514175
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: recon/chamfer
  value: 0.01573455147445202
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: vq_geometric
  value: 0.0015997383743524551
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/perplexity
  value: 6.76155424118042
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.775510311126709
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/dead_codes
  value: 0.0
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_pred
  value: 0.015162651427090168
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_copy
  value: 0.028391361236572266
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_shuffled
  value: 0.04297393932938576
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
