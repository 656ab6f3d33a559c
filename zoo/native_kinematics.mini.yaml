# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish model=native_kinematics trainer.enable_progress_bar=false
card_version: 2
name: native_kinematics.mini
description: Stage-1 native_kinematics latent action model trained on the embedded mini corpus (CPU recipe)
arch: native_kinematics
tag: mini
config:
  overrides: [experiment=zoo_publish, model=native_kinematics, trainer.enable_progress_bar=false]
  resolved:
    visual_encoder:
      _target_: gala_exp.models.components.visual.ConvSmall
      out_dim: 128
      channels: [32, 64, 128, 128, 128]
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
    point_encoder: null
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
      _target_: gala_exp.models.latent_action.geometry_variants.NativeGeometry
      _partial_: true
      hidden: 256
      tokens_per_frame: 2
      embodiment_dim: 32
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
  file: native_kinematics.mini.safetensors
  sha256: e7c9625acbea309d0582ddcacc3d2f4950ef78eb27204eeed6e98d8637ebb21b
  size: 7929018
  format: safetensors
fingerprint:
  file: native_kinematics.mini.fingerprint.safetensors
  sha256: 857075d22dadca25c08651e9a40bbec9127dfaa23fef02ca6d3fbc277f63331e
  size: 681244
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
  value: 0.058596838265657425
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/visual
  value: 0.020412348210811615
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_visual
  value: 0.00033083444577641785
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/native
  value: 0.008001896552741528
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_geometric
  value: 0.000295096542686224
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/visual
  value: 0.02009737677872181
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_visual
  value: 0.000289845367660746
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/native
  value: 0.008871969766914845
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_geometric
  value: 0.0002974701055791229
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/perplexity
  value: 10.5974760055542
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/used_codes
  value: 13.306122779846191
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
  value: 5.082952499389648
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.081632614135742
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
  value: 0.020538195967674255
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_copy
  value: 0.03217373043298721
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_shuffled
  value: 0.022922130301594734
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_pred
  value: 0.008110623806715012
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_copy
  value: 0.053611207753419876
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_shuffled
  value: 0.09804100543260574
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
