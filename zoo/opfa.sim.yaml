# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish_sim model=opfa trainer.enable_progress_bar=false
card_version: 2
name: opfa.sim
description: Stage-1 opfa latent action model trained on the embedded mini corpus plus the embedded GR-1 tabletop demonstrations
  (CPU recipe)
arch: opfa
tag: sim
config:
  overrides: [experiment=zoo_publish_sim, model=opfa, trainer.enable_progress_bar=false]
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
  file: opfa.sim.safetensors
  sha256: 8efa9d090444554a607b8236a01620f4cac4e943660fdd6ffafd5666149f3944
  size: 2632393
  format: safetensors
fingerprint:
  file: opfa.sim.fingerprint.safetensors
  sha256: 58470d3781f7c9cf0b38cdce7bec37b9d421b80884c66e0c565663a4909c1eba
  size: 695976
  rtol: 0.0001
  atol: 1.0e-06
  samples: 4
  code_version: 5ade5095e633e8aee5ecf1c482d18b72dbdffa67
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
code_version: 5ade5095e633e8aee5ecf1c482d18b72dbdffa67
metrics:
- name: loss
  value: 0.0135574322193861
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: recon/chamfer
  value: 0.011713811196386814
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: vq_geometric
  value: 0.0018436168320477009
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/perplexity
  value: 5.036970615386963
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: codebook/geometric/used_codes
  value: 7.050292491912842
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
  value: 0.011793665587902069
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_copy
  value: 0.014799355529248714
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
- name: chamfer_shuffled
  value: 0.03477822244167328
  evaluator: recon
  protocol: 'gala_exp.eval.recon: the model''s own val step over every batch of the val split, epoch means weighted by batch
    size, global seed 42'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)'
