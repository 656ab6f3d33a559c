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
  - override /recipe: stage1_cpu  # the anti-collapse switches (not in the paper) and their measured reasons
task_name: stage1
torch_threads: 2             # measured on 2 cores: 2 intra-op threads + 1 loader worker is the fastest mix
stage:
  optimizer:
    lr: 1.0e-3               # the mini run is ~100x shorter than 35,000 steps: a larger step size (Table VI: 1e-4)
data:
  batch_size: 16
  num_points: 256
  num_workers: 1
trainer:
  precision: ${gala:cpu_precision}  # Table VI's bf16-mixed where the CPU computes bf16 natively (AVX512-BF16/AMX:
                            # 10% off the run here), else 32-true (emulated bf16 is slower); the zoo publishes in fp32
  max_steps: 1000           # ~8 min for GALA on 2 cores (the visual latent needs it: see recipe/stage1_cpu)
  max_epochs: -1
  val_check_interval: 200    # steps between validations
  check_val_every_n_epoch: null
  limit_val_batches: 8
  gradient_clip_val: ${stage.gradient_clip_val}
  log_every_n_steps: 25
callbacks:
  model_checkpoint:
    every_n_train_steps: 200
