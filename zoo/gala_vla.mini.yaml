# Zoo card, written by gala_exp.zoo.publish (zoo/README.md); edit nothing by hand: rebuild with
#   python run.py experiment=zoo_publish_vla publish.closed_loop=/work/runs/s37/eval600_ns0
card_version: 2
name: gala_vla.mini
description: Stage-2 VLA (tiny Qwen2.5-VL + flow-matching DiT head) co-trained with the frozen gala.sim tokenizer on 600 disturbed
  scripted GR-1 tabletop demonstrations of the embedded suite (CPU recipe, experiment=stage2; chunks integrated from x_0 =
  0)
arch: gala_vla
tag: mini
config:
  overrides: [experiment=zoo_publish_vla, publish.closed_loop=/work/runs/s37/eval600_ns0]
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
      tune_visual: true
      min_pixels: 3136
      max_pixels: 1003520
      dtype: float32
    action_head:
      _target_: gala_exp.models.vla.action_head.FlowMatchingActionHead
      _partial_: true
      action_dim: 128
      action_horizon: 16
      max_state_dim: 128
      hidden_size: 128
      input_embedding_dim: 128
      num_layers: 2
      num_heads: 8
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
      inference_noise_scale: 0.0
      mask_context: true
      category_init_std: null
    stage1:
      _target_: gala_exp.zoo.load
      name: gala.sim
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
    scheduler:
      _target_: torch.optim.lr_scheduler.CosineAnnealingLR
      _partial_: true
      T_max: 6000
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
            right_arm: [-0.014340823081691724, 0.005639261004738791, 0.005255061759620193, 0.024108986161226222, 0.004444633029385917,
              0.0014081014824192406, -0.012604235996540852]
            right_hand: [0.17166197347941123, 0.16126434974423634, 0.1797407660466274, 0.16351162449806092, 0.15073185787212062,
              -0.14316452597894683]
            left_arm: [-0.00949530246245371, -0.004477950268409164, -0.004662604757666484, 0.008355681075306943, -0.0006759981756502585,
              0.0016619488417180099, 0.0001870622349177167]
            left_hand: [-0.001955640830124772, -0.0027706761632089677, -0.003033689237075203, -0.0029756742220183835, -0.0030351849594080936,
              -0.004203457791245091]
            waist: [0.005813305181992681, 0.0036084509107583308, 0.0015988307701821818]
          std:
            right_arm: [0.05826045138210882, 0.06016593794922531, 0.07455644971613777, 0.1289058683715452, 0.07171699678513528,
              0.06714540828389583, 0.12919852135107418]
            right_hand: [0.4544692682743409, 0.42332269168702014, 0.42930262891042603, 0.4301102442738379, 0.2610844584835753,
              0.2728931065778517]
            left_arm: [0.11235631567913601, 0.044149723079165905, 0.07467616262700945, 0.07768313038200805, 0.05865764025075711,
              0.04558906085894949, 0.05709813589016489]
            left_hand: [0.010800537406296272, 0.00215932315046133, 0.0017592098749621332, 0.0014597317815104392, 0.0041071273580386,
              0.0024212587442217193]
            waist: [0.10276840248989104, 0.03219129976899502, 0.026567103325290983]
        state_keys:
        - [right_arm, 7]
        - [right_hand, 6]
        - [left_arm, 7]
        - [left_hand, 6]
        - [waist, 3]
        state_encoding: sin_cos
        action_horizon: 16
        video:
          content_top: 0.16796875
          content_height: 0.65625
          crop_scale: 0.95
          size: 112
          brightness: 0.3
          contrast: 0.4
          saturation: 0.5
          hue: 0.08
        relative_actions: true
    denoised_validation: true
    denoised_validation_every: null
    code_cache: /work/runs/s37/publish2/code_cache
weights:
  file: gala_vla.mini.safetensors
  sha256: 5d2d62ece60b2814a7974a954bc3122bd39bcde4c686448c537621712e8a4318
  size: 23356440
  format: safetensors
fingerprint:
  file: gala_vla.mini.fingerprint.safetensors
  sha256: a3b2c29d9329662add52b30b4b18ed2a6e6266c53d57206173990916fdc8de79
  size: 199006
  rtol: 0.0001
  atol: 1.0e-06
  samples: 2
  code_version: 04ab88e60ed842b8009ce61612835e1eee86cbd5
data:
  dataset: sim_demos
  seed: 42
  steps: 6000
  overrides: []
  contract:
    corpus: sim_demos
    corpus_version: null
    corpus_seed: null
    corpus_scale: null
    sources: [PnPCanFromPlateToBin, PnPCanFromCuttingboardToPan, PnPCanFromPlacematToBasket, PnPCanToBoxClose, PnPCanFromPlateToBin_seed1,
      PnPCanFromCuttingboardToPan_seed1, PnPCanFromPlacematToBasket_seed1, PnPCanToBoxClose_seed1, PnPCanFromPlateToBin_seed2,
      PnPCanFromCuttingboardToPan_seed2, PnPCanFromPlacematToBasket_seed2, PnPCanToBoxClose_seed2]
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
      source: zoo:gala.sim
      sha256: 3de75c53fe92ee42775495acec83aeaa6ecb4260bdab668742591cd706ea31c2
      steps: 1000
      code_version: 5df3bedf16d3609cb2137837d21d10330c2252db
    visual_tokenizer: null
    text_tokenizer:
      source: gala_exp/models/vla/tiny_bpe_768.json
      sha256: 6f641a4fd2fe8de5659a43dbbb38412551b7539fc6ba3f07f156bdbc219e5842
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
code_version: 04ab88e60ed842b8009ce61612835e1eee86cbd5
metrics:
- name: denoised_action_mse
  value: 0.17483180028718734
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: baseline_mean_action_mse
  value: 0.8936724636776554
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_entries
  value: 1525632.0
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: baseline_copy_state_mse
  value: 1.3430791074412112
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/right_arm
  value: 0.03720945158616039
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/right_hand
  value: 0.1624469123297431
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/left_arm
  value: 0.02535453679840804
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/left_hand
  value: 0.0032820130292009544
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: action_rmse_rad/waist
  value: 0.023132214824114494
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_accuracy
  value: 0.3769768857172806
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_majority_accuracy
  value: 0.30459245742092456
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: bridge_chance_accuracy
  value: 0.09375
  evaluator: vla_offline
  protocol: 'gala_exp.eval.vla_offline: the head''s Euler steps from the head''s x_0 (its inference_noise_scale x noise seeded
    10000+batch) over the val split; MSE in normalised action units over the valid entries; the model''s own statistics'
  seeds: [42]
  split: val
- name: closed_loop/success
  value: 0.66
  evaluator: sim_mini
  protocol: 'App. C closed loop: 50 episodes per task, 720 steps, 16 actions per query, evaluation seed 42, x_0 = 0 x noise,
    4 Euler steps; 132/200 episodes succeeded, 0 errored (counted as failures); mean over tasks'
  seeds: [42]
  split: closed_loop
- name: closed_loop/success/PnPCanFromPlateToBin
  value: 0.8
  evaluator: sim_mini
  protocol: 'App. C closed loop: 50 episodes per task, 720 steps, 16 actions per query, evaluation seed 42, x_0 = 0 x noise,
    4 Euler steps; 40/50, Wilson 95% [0.670, 0.888], 0 errored'
  seeds: [42]
  split: closed_loop
- name: closed_loop/success/PnPCanFromCuttingboardToPan
  value: 0.56
  evaluator: sim_mini
  protocol: 'App. C closed loop: 50 episodes per task, 720 steps, 16 actions per query, evaluation seed 42, x_0 = 0 x noise,
    4 Euler steps; 28/50, Wilson 95% [0.423, 0.688], 0 errored'
  seeds: [42]
  split: closed_loop
- name: closed_loop/success/PnPCanFromPlacematToBasket
  value: 0.64
  evaluator: sim_mini
  protocol: 'App. C closed loop: 50 episodes per task, 720 steps, 16 actions per query, evaluation seed 42, x_0 = 0 x noise,
    4 Euler steps; 32/50, Wilson 95% [0.501, 0.759], 0 errored'
  seeds: [42]
  split: closed_loop
- name: closed_loop/success/PnPCanToBoxClose
  value: 0.64
  evaluator: sim_mini
  protocol: 'App. C closed loop: 50 episodes per task, 720 steps, 16 actions per query, evaluation seed 42, x_0 = 0 x noise,
    4 Euler steps; 32/50, Wilson 95% [0.501, 0.759], 0 errored'
  seeds: [42]
  split: closed_loop
license: Apache-2.0
paper: 'GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-b, Table VII)'
