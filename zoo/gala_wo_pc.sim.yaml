# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish_sim model=gala_wo_pc trainer.enable_progress_bar=false
card_version: 2
name: gala_wo_pc.sim
description: Stage-1 gala_wo_pc latent action model trained on the embedded mini corpus plus the embedded GR-1 tabletop demonstrations
  (CPU recipe)
arch: gala_wo_pc
tag: sim
config:
  overrides: [experiment=zoo_publish_sim, model=gala_wo_pc, trainer.enable_progress_bar=false]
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
  file: gala_wo_pc.sim.safetensors
  sha256: 158adf2d134f17ed986cf2c6ba06023a035511611dd871c59b23c87ec0ba4eac
  size: 6745433
  format: safetensors
fingerprint:
  file: gala_wo_pc.sim.fingerprint.safetensors
  sha256: b7b8c645aaadaaffed1994398374723e92f71edaa828bf6a7d7f5169f27401f6
  size: 612156
  rtol: 0.0001
  atol: 1.0e-06
  samples: 4
  code_version: 72dbd7e976ea250eddb59d2c7b13dccd89b4dbbc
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
code_version: 72dbd7e976ea250eddb59d2c7b13dccd89b4dbbc
metrics:
- name: loss
  value: 0.030622873455286026
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/visual
  value: 0.013852458447217941
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: forward/vq_visual
  value: 0.0018223336664959788
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/visual
  value: 0.01319834403693676
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: backward/vq_visual
  value: 0.001749733928591013
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/perplexity
  value: 8.748221397399902
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/visual/used_codes
  value: 12.148537635803223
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
  value: 0.013884076848626137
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
  value: 0.021701229736208916
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
