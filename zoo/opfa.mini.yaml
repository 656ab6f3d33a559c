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
    visual_encoder: null
    visual_codebook: null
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
    transformer: null
    visual_decoder: null
    geometry:
      _target_: gala_exp.models.latent_action.geometry_variants.OPFAGeometry
      _partial_: true
      hidden: 128
      chunk_size: 256
    _target_: gala_exp.models.latent_action.module.LatentActionModule
    latent_dim: 128
    point_encoder:
      _target_: gala_exp.models.components.points.PointNetEncoder
      out_dim: 128
      num_tokens: 8
      hidden: [64, 128, 256]
      pooling: max
      num_heads: 4
    visual_target_momentum: null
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
  sha256: ab041b5fe5d705e20dc09a7c16b1c8e0632bb4b616bbe745943c844a79e5557c
  size: 2632393
  format: safetensors
fingerprint:
  file: opfa.mini.fingerprint.safetensors
  sha256: c00010117c502b2a7bfec6d742a5515a9f32358eee1a8a61f882cb72387bbc2d
  size: 695880
  rtol: 0.0001
  atol: 1.0e-06
  samples: 4
  code_version: df1ce4d187ea16b8b095bfcf7d166de09f1ebfe8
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
code_version: df1ce4d187ea16b8b095bfcf7d166de09f1ebfe8
metrics:
- name: loss
  value: 0.020184887573122978
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: recon/chamfer
  value: 0.018101735040545464
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: vq_geometric
  value: 0.002083154395222664
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/perplexity
  value: 6.677343845367432
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.836734771728516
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
  value: 0.01660069078207016
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_copy
  value: 0.028344109654426575
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_shuffled
  value: 0.04226253554224968
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
