# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish model=gala
card_version: 1
name: gala.mini
description: Stage-1 gala latent action model trained on the embedded mini corpus (CPU recipe)
arch: gala
tag: mini
config:
  overrides: [experiment=zoo_publish, model=gala]
  resolved:
    visual_encoder:
      _target_: gala_exp.models.components.visual.ConvSmall
      out_dim: 128
      channels: [32, 64, 128, 128]
      weights: null
      frozen: true
    point_encoder:
      _target_: gala_exp.models.components.points.PointNetEncoder
      out_dim: 128
      num_tokens: 8
      hidden: [64, 128, 256]
      pooling: max
      num_heads: 4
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
    visual_target_momentum: 1.0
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
      _target_: gala_exp.models.latent_action.geometry_variants.PointsSharedGeometry
      _partial_: true
      hidden: 128
      chunk_size: 256
      decoder_start_tokens: false
      decoder_latent_norm: true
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
  file: gala.mini.safetensors
  sha256: f7c1a56e4fde6b9734772aee34e33c4f4ccb65cf064898944016fca9f1022bf7
  size: 8059518
  format: safetensors
data:
  dataset: mini
  seed: 42
  steps: 600
  overrides: []
code_version: 404549e60365d63570549eeed5a6b145f31c6329-dirty
metrics:
- name: loss
  value: 0.07829557359218597
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/visual
  value: 0.020123930647969246
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_visual
  value: 0.0001848445535870269
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/chamfer
  value: 0.01885272189974785
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_geometric
  value: 0.0002950724447146058
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/visual
  value: 0.02018870785832405
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_visual
  value: 0.00022645971330348402
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/chamfer
  value: 0.01818012073636055
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_geometric
  value: 0.00024371786275878549
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/perplexity
  value: 10.026947975158691
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/used_codes
  value: 12.489795684814453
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
- name: codebook/geometric/perplexity
  value: 5.570375919342041
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.244897842407227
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
- name: visual_pred
  value: 0.020261257886886597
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
  value: 0.020805252715945244
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_pred
  value: 0.0188897754997015
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_copy
  value: 0.03318595141172409
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_shuffled
  value: 0.031263478100299835
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
