# One GPU, bf16 mixed precision (what the paper trains with).
defaults:
  - cpu
  - _self_
accelerator: gpu
devices: 1
precision: bf16-mixed
