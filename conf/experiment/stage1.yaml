# @package _global_
# Stage 1 on the embedded mini corpus, on CPU, in minutes: the main job of a fresh checkout.
#   python run.py experiment=stage1                      # GALA
#   python run.py experiment=stage1 model=metis          # any of gala | gala_wo_pc | opfa | metis | native_kinematics
# Makes the mini corpus under ${paths.data_dir}/mini if it is absent, trains, validates (collapse diagnostics:
# Chamfer of the prediction vs copy-the-start vs shuffled codes; codebook perplexity), checkpoints
# (checkpoints/last.ckpt; resume with `hydra.run.dir=<run dir> ckpt_path=last`), writes metrics.json and
# recon.png. Smaller than the paper on purpose: 256 points per hand, 96x96 images, a frozen 5-stage conv_small
# (experiment=stage1_paper has every Table VI value).
defaults:
  - override /data: mini
  - override /stage: stage1
  - override /trainer: cpu
task_name: stage1
torch_threads: 2             # measured on 2 cores: 2 intra-op threads + 1 loader worker is the fastest mix
# Anti-collapse switches read by every conf/model file (absent = the paper's recipe, as in stage1_paper). Measured
# on this corpus (val, 2026-12-14): without them both codebooks sit on one code and pred == shuffled. With them
# GALA's geometric codes are used (perplexity ~6 of 8) and carry the sample's motion (1,000 steps: Chamfer pred
# 0.016 < shuffled 0.038 < copy 0.039). The visual latent needed two more: a frozen ConvSmall (as the paper freezes
# DINOv2; a trainable one collapses to one code even with FiLM, an entropy term or an unquantised latent) and a
# coarser token grid. At patch stride 16 (6x6 tokens) random-conv feature changes are high-dimensional (the top 16
# principal components explain 16% of their variance) and the latent stayed 2-4% below shuffled codes after 600
# steps; at stride 32 (3x3 tokens per view) GALA's visual pred is 10% below shuffled after 1,000 steps (0.0210 vs
# 0.0234; copy 0.0336), and the visual branch costs ~4x less per step, which pays for the longer run.
anti_collapse:
  motion_tokens: true                # encoder also reads LayerNorm(goal - start) tokens
  point_decoder_start_tokens: false  # point decoder: latent + start xyz only, so the goal must come via the latent
  point_decoder_latent_norm: true    # LayerNorm the latent before the point decoder's FiLM MLP
  cosine_codes: true                 # cosine lookup in both codebooks (Table VI sizes, commitment 0.25 unchanged)
  dead_code_threshold: 20            # restart unused codes sooner than vq.yaml's 100 (a 1,000 step run)
  visual_entropy_weight: 0.0         # 0.05 spreads visual codes (perplexity ~14) but they stay unused: pred == shuffled
  geometric_entropy_weight: 0.0
  visual_decoder_film: false         # FiLM every decoder patch from the latent: not needed at 3x3 tokens
  visual_encoder_frozen: true        # ConvSmall frozen at its (seeded) random init: targets = its own features
  visual_encoder_channels: [32, 64, 128, 128, 128]  # 5 stride-2 stages: patch stride 32, 3x3 tokens per 96x96 view
stage:
  optimizer:
    lr: 1.0e-3               # the mini run is ~100x shorter than 35,000 steps: a larger step size (Table VI: 1e-4)
data:
  batch_size: 16
  num_points: 256
  num_workers: 1
trainer:
  max_steps: 1000           # ~8.5 min for GALA on 2 cores (the visual latent needs it: see anti_collapse)
  max_epochs: -1
  val_check_interval: 200    # steps between validations
  check_val_every_n_epoch: null
  limit_val_batches: 8
  gradient_clip_val: ${stage.gradient_clip_val}
  log_every_n_steps: 25
callbacks:
  model_checkpoint:
    every_n_train_steps: 200
