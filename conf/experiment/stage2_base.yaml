# @package _global_
# Stage 2's base on the embedded data, on CPU, in minutes: the tiny Qwen2.5-VL-class VLA co-trained on the scripted
# demonstrations' actions (flow matching) and on a frozen stage-1 tokenizer's codes (the bridge). The recipe that
# succeeds in closed loop builds on it: experiment=stage2 (conf/experiment/stage2.yaml).
#   python run.py experiment=make_sim_demos        # first: the demonstrations (data/sim_demos)
#   python run.py experiment=stage2_base            # GALA's tokenizer (zoo gala.mini)
#   python run.py experiment=stage2_base model/tokenizer=gala_wo_pc   # any of conf/model/tokenizer/ (App. C: all five)
# Writes checkpoints/last.ckpt (resume: hydra.run.dir=<run dir> ckpt_path=last), metrics.json with
# val/denoised_action_mse beside val/baseline_mean_action_mse and val/baseline_copy_state_mse, and val/bridge_accuracy
# beside val/bridge_majority_accuracy and val/bridge_chance_accuracy.
defaults:
  - override /data: sim_demos
  - override /model: vla
  - override /stage: stage2
  - override /trainer: cpu
  - override /callbacks: none
task_name: stage2_base
torch_threads: 2
data:
  batch_size: 8
  num_workers: 1
trainer:
  max_steps: 2000          # ~7 min on 2 cores; the denoised error passes the copy-the-state baseline near 1,500
  max_epochs: -1
  val_check_interval: 500
  check_val_every_n_epoch: null
  limit_val_batches: 16    # 128 validation samples (the seeded order mixes the 4 validation episodes)
  log_every_n_steps: 10
  precision: 32
model:
  optimizer:
    lr: 1.0e-3             # the embedded run is 10x shorter than 20,000 steps and the model ~1/1000 the size
                           # (Table VII: 5e-5)
  action_head:
    dropout: 0.0           # *reading*: no dropout for the 2,000-step CPU run (GR00T's 0.2 halves its progress
    vl_dropout: 0.0        # at 600 steps: denoised error 0.83 with it vs 0.69 without, on 480 demonstration frames)
callbacks:
  model_checkpoint:
    _target_: pytorch_lightning.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: "step{step:07d}"
    auto_insert_metric_name: false
    save_last: true
    save_top_k: 1
    monitor: null
    every_n_train_steps: 500
