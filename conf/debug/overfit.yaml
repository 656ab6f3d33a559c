# @package _global_
# Overfit a few batches: the losses must go to ~0 if the model can learn at all.
# python run.py debug=overfit
defaults:
  - default                     # CPU, one device (debug/default.yaml)
  - override /logger: csv       # logging on again: the falling losses are what this run shows
trainer:
  overfit_batches: 2
  max_epochs: 50
  num_sanity_val_steps: 0
