# @package _global_
# Stage 2 at the paper's scale, every Table VII value: the authors' layout (Qwen2.5-VL-3B from a local directory +
# the released DiT head), the 24 RoboCasa-GR1 tabletop datasets, 8 GPUs x 32 = 256, 20,000 steps, lr 5e-5, action
# 1.0 + bridge 0.1, FlashAttention-2 (SDPA with a log line where it is not installed), FSDP without activation
# checkpointing (4.83B parameters with fp32 AdamW state are ~77 GB: plain DDP cannot hold them per GPU).
#   python run.py experiment=stage2_paper model.backbone.path=/path/to/Qwen2.5-VL-3B-Instruct \
#       model.stage1.source=<the stage-1 run>/checkpoints/step0035000.ckpt
# The stage-1 tokenizer has no default here (Table VII: the 35,000-step checkpoint of experiment=stage1_paper):
# without model.stage1.source the run stops, naming that key. Its step count (the checkpoint's global_step, or a
# zoo card's data.steps for model.stage1.source=zoo:<name>) must be 35,000: another count is refused unless
# model.stage1.expect_steps=null.
# Readings (Table VII is silent): bf16-mixed, AdamW with weight decay 1e-5, constant learning rate, no warmup.
# Precision: the weights load in fp32 and Lightning's bf16-mixed runs the forward under bf16 autocast; with FSDP the
# same setting is FSDP mixed precision (bf16 compute) over the fp32 sharded parameters, so the optimiser updates
# fp32 masters (~77 GB with AdamW state, ~9.7 GB per GPU sharded over 8).
defaults:
  - override /data: robocasa_gr1
  - override /model: vla
  - override /model/backbone: qwen2_5_vl_3b
  - override /model/action_head: released
  - override /model/tokenizer: null     # no zoo entry: the stage-1 checkpoint below, given explicitly
  - override /stage: stage2
  - override /trainer: paper_8gpu
  - override /callbacks: none
task_name: stage2_paper
data:
  batch_size: ${stage.batch_size}         # Table VII: per-GPU batch size 32
  image_size: [256, 256]                  # RoboCasa's recorded ego view; the GR-1 transform crops and resizes to 224
  denoised_fraction: ${stage.denoised_fraction}    # App. E-b: the 0.1% denoised split beside the 1% one
  eval_samples: ${stage.validation_samples}        # App. E-b: each evaluation 10 x 32 samples, over all ranks
  stage2:
    video: {}
    stage1_input:                         # the stage-1 tokenizer's contract (Table VI: 224 x 224 views)
      image_size: [224, 224]
      num_views: 2
model:
  stage1:                                 # the frozen stage-1 tokenizer (Table VII: its 35,000-step checkpoint)
    _target_: gala_exp.sources.load_stage1
    source: ???                           # required: a stage-1 Lightning checkpoint (or zoo:<name>)
    expect_steps: 35000                   # Table VII; a different recorded count is refused (null: no check)
  visual_stage1: null                     # GALA has its own visual codes
  backbone:
    attn_implementation: flash_attention_2  # Table VII (falls back to SDPA with a log line)
    dtype: float32                        # fp32 master weights; bf16-mixed computes in bf16 (in bf16 storage
                                          # 0.02 + 5e-5 == 0.02: AdamW at lr 5e-5 would not move most weights)
  optimizer:
    lr: 5.0e-5                            # Table VII
  denoised_validation_every: ${stage.denoised_validation_every}  # App. E-b: the 4-step inference every 10,000 steps
  loss_weights:
    action: 1.0                           # Table VII
    bridge: 0.1                           # Table VII
trainer:
  max_steps: ${stage.max_steps}           # Table VII: 20,000
  max_epochs: -1
  accumulate_grad_batches: 1              # Table VII: gradient accumulation 1
  precision: ${stage.precision}
  gradient_clip_val: null                 # *reading*: Table VII names none
  strategy: fsdp                          # Lightning's FSDPStrategy: activation checkpointing off by default
                                          # (Table VII: FSDP activation checkpointing disabled)
  val_check_interval: ${stage.validation_every}
  check_val_every_n_epoch: null
  limit_val_batches: 1.0                  # every batch of data.eval_samples (limit_val_batches would count per rank)
callbacks:
  model_checkpoint:
    _target_: pytorch_lightning.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: "step{step:07d}"
    auto_insert_metric_name: false
    save_last: true
    save_top_k: -1
    monitor: null
    every_n_train_steps: ${stage.checkpoint_every}  # Table VII's run: every 4,000 steps
