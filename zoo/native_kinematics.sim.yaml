# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish_sim model=native_kinematics trainer.enable_progress_bar=false
card_version: 2
name: native_kinematics.sim
description: Stage-1 native_kinematics latent action model trained on the embedded mini corpus plus the embedded GR-1 tabletop
  demonstrations (CPU recipe)
arch: native_kinematics
tag: sim
config:
  overrides: [experiment=zoo_publish_sim, model=native_kinematics, trainer.enable_progress_bar=false]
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
    _target_: gala_exp.models.latent_action.module.LatentActionModule
    latent_dim: 128
    point_encoder: null
    visual_target_momentum: 1.0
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
  file: native_kinematics.sim.safetensors
  sha256: 01ebd5725732d50be3e390f42aa7643db87143be2de9d373df3287a95824710e
  size: 7929010
  format: safetensors
fingerprint:
  file: native_kinematics.sim.fingerprint.safetensors
  sha256: 0b34dd07fa41dd8143113b6a679292e316ecaabd0f1cb2066b0b6535ea446ec6
  size: 681340
  rtol: 0.0001
  atol: 1.0e-06
  samples: 4
  code_version: f732734ec28671c1072ecf68c1f292a7afd43f35
data:
  dataset: mini_sim
  seed: 42
  steps: 1000
  overrides: []
  contract:
    corpus: mini_sim
    corpus_version: '1'
    corpus_seed: 0
    corpus_scale: default
    sources: [human, robotiq, gr1, inspire, sim_plate, sim_cuttingboard, sim_placemat, sim_box]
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
code_version: f732734ec28671c1072ecf68c1f292a7afd43f35
metrics:
- name: loss
  value: 0.04025569558143616
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/visual
  value: 0.01451198011636734
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_visual
  value: 0.000549681019037962
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/native
  value: 0.005240139551460743
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_geometric
  value: 0.0003866919141728431
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/visual
  value: 0.013993209227919579
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_visual
  value: 0.0005645211786031723
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/native
  value: 0.004576254636049271
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_geometric
  value: 0.00043322148849256337
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/perplexity
  value: 11.87961483001709
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/used_codes
  value: 14.335672378540039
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
  value: 4.287722110748291
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.201949119567871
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
  value: 0.01454432774335146
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_copy
  value: 0.024688761681318283
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: visual_shuffled
  value: 0.02175286039710045
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_pred
  value: 0.005430829245597124
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_copy
  value: 0.021144075319170952
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: native_shuffled
  value: 0.09876715391874313
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
