# @package _global_
# A short but complete run: few batches per epoch, two epochs, checkpoints and logging on.
# python run.py debug=limit
defaults:
  - default                     # CPU, one device (debug/default.yaml)
  - override /logger: csv       # logging on again: this run is meant to be read
trainer:
  max_epochs: 2
  limit_train_batches: 4
  limit_val_batches: 2
  limit_test_batches: 2
