# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish model=gala_wo_pc
card_version: 1
name: gala_wo_pc.mini
description: Stage-1 gala_wo_pc latent action model trained on the embedded mini corpus (CPU recipe)
arch: gala_wo_pc
tag: mini
config:
  overrides: [experiment=zoo_publish, model=gala_wo_pc]
  resolved:
    visual_encoder:
      _target_: gala_exp.models.components.visual.ConvSmall
      out_dim: 128
      channels: [32, 64, 128, 128]
      weights: null
      frozen: true
    visual_codebook:
      _target_: gala_exp.models.components.quantizer.VectorQuantizer
      num_codes: 16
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
    point_encoder: null
    visual_target_momentum: 1.0
    geometric_codebook: null
    transformer:
      _target_: gala_exp.models.components.transformer.SpatioTemporalTransformer
      dim: 128
      depth: 4
      num_heads: 4
      mlp_ratio: 4.0
      num_visual_queries: 4
      num_geometric_queries: 4
      max_geometric_streams: 2
      cross_modal: false
      motion_tokens: true
    visual_decoder:
      _target_: gala_exp.models.components.decoders.VisualDecoder
      _partial_: true
      depth: 2
      num_heads: 4
      mlp_ratio: 4.0
      loss: mse
      film: false
      num_latent_tokens: 4
    geometry:
      _target_: gala_exp.models.latent_action.geometry_variants.NoGeometry
      _partial_: true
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
  file: gala_wo_pc.mini.safetensors
  sha256: 8480c6b3d039c9c3030edd9c73587b727bae8096dc82fd23650047b76559e4ee
  size: 6153681
  format: safetensors
data:
  dataset: mini
  seed: 42
  steps: 600
  overrides: []
code_version: 404549e60365d63570549eeed5a6b145f31c6329
metrics:
- name: loss
  value: 0.04107647389173508
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/visual
  value: 0.019933423027396202
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_visual
  value: 0.0005435413913801312
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/visual
  value: 0.02012544684112072
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_visual
  value: 0.00047406097291968763
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/perplexity
  value: 8.247733116149902
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/used_codes
  value: 11.081632614135742
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/dead_codes
  value: 0.0
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_pred
  value: 0.020069751888513565
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_copy
  value: 0.03097359649837017
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_shuffled
  value: 0.02076108008623123
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
