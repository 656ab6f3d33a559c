# The paper's scale (App. E, Tables VI/VII): 8 GPUs, DDP, bf16-mixed, gradient clip 0.1.
# Per-GPU batch size lives in the data config (stage 1: 8 -> 64 total; stage 2: 32 -> 256 total).
defaults:
  - cpu
  - _self_
accelerator: gpu
devices: 8
num_nodes: 1
strategy: ddp              # FSDP optional: trainer.strategy=fsdp
precision: bf16-mixed
gradient_clip_val: 0.1
sync_batchnorm: false
