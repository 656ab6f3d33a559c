# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish_vla trainer.enable_progress_bar=false
card_version: 2
name: gala_vla.mini
description: Stage-2 VLA (tiny Qwen2.5-VL + flow-matching DiT head) co-trained with the frozen gala.mini tokenizer on the
  embedded GR-1 tabletop demonstrations (CPU recipe)
arch: gala_vla
tag: mini
config:
  overrides: [experiment=zoo_publish_vla, trainer.enable_progress_bar=false]
  resolved:
    backbone:
      _target_: gala_exp.models.vla.backbone.QwenVLBackbone
      _partial_: true
      pretrained: false
      path: null
      text:
        vocab_size: 1024
        hidden_size: 128
        intermediate_size: 256
        num_hidden_layers: 2
        num_attention_heads: 4
        num_key_value_heads: 2
        max_position_embeddings: 4096
        rms_norm_eps: 1.0e-06
        rope_parameters:
          rope_type: default
          rope_theta: 1000000.0
          mrope_section: [4, 6, 6]
      vision:
        depth: 2
        hidden_size: 64
        intermediate_size: 128
        num_heads: 4
        patch_size: 14
        temporal_patch_size: 2
        spatial_merge_size: 2
        out_hidden_size: 128
        fullatt_block_indexes: [1]
        window_size: 112
        tokens_per_second: 2
      attn_implementation: sdpa
      tune_llm: true
      tune_projector: true
      tune_visual: false
      min_pixels: 3136
      max_pixels: 1003520
      dtype: float32
    action_head:
      _target_: gala_exp.models.vla.action_head.FlowMatchingActionHead
      _partial_: true
      action_dim: 128
      action_horizon: 16
      max_state_dim: 128
      hidden_size: 64
      input_embedding_dim: 64
      num_layers: 2
      num_heads: 4
      head_dim: 16
      vl_layers: 1
      vl_heads: 4
      vl_head_dim: 32
      max_num_embodiments: 32
      max_seq_len: 1024
      num_target_vision_tokens: 0
      dropout: 0.0
      vl_dropout: 0.0
      final_dropout: true
      noise_beta_alpha: 1.5
      noise_beta_beta: 1.0
      noise_s: 0.999
      num_timestep_buckets: 1000
      num_inference_timesteps: 4
      mask_context: true
      category_init_std: null
    stage1:
      _target_: gala_exp.zoo.load
      name: gala.mini
    visual_stage1: null
    _target_: gala_exp.models.vla.module.VLAModule
    tokenizer:
      _target_: gala_exp.models.vla.tokenizer.load_tokenizer
      path: null
      pretrained: false
    bridge_streams: null
    bridge_head: per_codebook
    single_codebook_size: 128
    loss_weights:
      action: 1.0
      bridge: 0.1
    halve_loss: false
    tune_all_llm_embedding: false
    optimizer:
      _target_: torch.optim.AdamW
      _partial_: true
      lr: 0.001
      weight_decay: 1.0e-05
    scheduler: null
    metadata:
      gr1_fourier:
        embodiment_id: 24
        action:
          keys:
          - [right_arm, 7]
          - [right_hand, 6]
          - [left_arm, 7]
          - [left_hand, 6]
          - [waist, 3]
          pad: 128
          min_std: 1.0e-06
          mean:
            right_arm: [-0.3201969206061738, -0.15416156504643508, -0.04017796562202671, -1.0824102391561148, -0.013490257485563005,
              0.11213662567966201, -0.4245159825649462]
            right_hand: [0.6989045047253618, 0.6989045047253618, 0.6989045047253618, 0.6989045047253618, 0.289355350002404,
              1.0466525523826515]
            left_arm: [0.03601882383079058, 0.07381202421356992, -0.02371748985359505, -1.813868033665335, 0.017950742745705732,
              0.00235395610164893, -0.028637811439331154]
            left_hand: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            waist: [0.03271364645526847, 0.25021818137727103, 0.0032750138301465403]
          std:
            right_arm: [0.16234845615297455, 0.13231680235077406, 0.2534141539730241, 0.33168181871823466, 0.10087267574030037,
              0.08755941310459303, 0.3299698183213575]
            right_hand: [0.757326232851892, 0.757326232851892, 0.757326232851892, 0.757326232851892, 0.31354268722245887,
              0.503066429158065]
            left_arm: [0.2514124739641258, 0.035809997728572414, 0.179288677893539, 0.1301832116346393, 0.12199459591444706,
              0.06019046450791511, 0.10174934158262136]
            left_hand: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            waist: [0.2986617782015796, 0.01768641105840973, 0.0148970835019216]
        state_keys:
        - [right_arm, 7]
        - [right_hand, 6]
        - [left_arm, 7]
        - [left_hand, 6]
        - [waist, 3]
        state_encoding: sin_cos
        action_horizon: 16
    denoised_validation: true
weights:
  file: gala_vla.mini.safetensors
  sha256: 1806c29fc47e51e81855ca9fa17410b62067cc510e2fe06f6014997f9cdd35e2
  size: 10422248
  format: safetensors
fingerprint:
  file: gala_vla.mini.fingerprint.safetensors
  sha256: dfc89e61c1a09fc938b3e49992c0e0b2aa9418f235b26bb7fd9fd97a1dbef633
  size: 521664
  rtol: 0.0001
  atol: 1.0e-06
  samples: 2
  code_version: 3680c3675d5a1832ca6fc690048ee7a7098f89c1
data:
  dataset: sim_demos
  seed: 42
  steps: 2000
  overrides: []
  contract:
    corpus: sim_demos
    corpus_version: null
    corpus_seed: null
    corpus_scale: null
    sources: [PnPCanFromPlateToBin, PnPCanFromCuttingboardToPan, PnPCanFromPlacematToBasket, PnPCanToBoxClose]
    embodiments: [human_hand, robotiq_2f85, gr1_fourier, inspire, panda_gripper, xhand]
    image_size: [128, 128]
    num_views: 1
    num_points: 256
    num_keypoints: 11
    native_dim: 12
    point_scale: 10.0
    pair_frame: own
    axis_convention: null
    goal_offset_s: 0.8
    frames: [start, goal]
  stage2:
    tokenizer:
      source: zoo:gala.mini
      sha256: bd8646656469ae0dd7358b31e836bec564c32a868dc5b43a0c91eac3f042977d
      steps: 1000
      code_version: df1ce4d187ea16b8b095bfcf7d166de09f1ebfe8
    visual_tokenizer: null
    bridge_streams:
    - name: visual
      num_tokens: 4
      codebook_size: 16
      codebook: visual
    - name: geometric
      num_tokens: 4
      codebook_size: 8
      codebook: geometric
    embodiment_ids:
      gr1_fourier: 24
code_version: a3c74b1c2f57e35badf5bca3a0c63422965f2cd0
metrics:
- name: denoised_action_mse
  value: 0.22741949345767132
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: baseline_mean_action_mse
  value: 0.8204682222558831
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_entries
  value: 507152.0
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: baseline_copy_state_mse
  value: 0.24292426147374285
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/right_arm
  value: 0.1056631091016884
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/right_hand
  value: 0.3408205336806406
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/left_arm
  value: 0.06762374502891581
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/left_hand
  value: 0.13955456189025472
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/waist
  value: 0.06153076924840167
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_accuracy
  value: 0.479414455653982
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_majority_accuracy
  value: 0.4794144556267155
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_chance_accuracy
  value: 0.09375
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from noise seeded 10000+batch over the val split; MSE in normalised
    action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-b, Table VII)'
