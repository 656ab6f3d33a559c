# Data-parallel over N processes. On CPU it uses gloo (`trainer=ddp trainer.devices=2`), on GPUs NCCL.
defaults:
  - cpu
  - _self_
accelerator: cpu
devices: 2
strategy: ddp              # Lightning starts one process per device; the samplers shard by rank
