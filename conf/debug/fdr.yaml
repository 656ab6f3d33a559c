# @package _global_
# Fast dev run: one train and one validation batch on CPU, no logger, no checkpoints.
# python run.py debug=fdr
defaults:
  - default                     # CPU, one device, no logger (debug/default.yaml)
  - override /callbacks: none
trainer:
  fast_dev_run: true
  enable_checkpointing: false
