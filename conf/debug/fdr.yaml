# @package _global_
# Fast dev run: one train and one validation batch on CPU, no logger, no checkpoints.
# python run.py debug=fdr
defaults:
  - override /logger: none
  - override /callbacks: none
task_name: debug
trainer:
  accelerator: cpu
  devices: 1
  fast_dev_run: true
  enable_checkpointing: false
