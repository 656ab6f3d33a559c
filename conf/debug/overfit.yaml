# @package _global_
# Overfit a few batches: the losses must go to ~0 if the model can learn at all.
# python run.py debug=overfit
task_name: debug
trainer:
  accelerator: cpu
  devices: 1
  overfit_batches: 2
  max_epochs: 50
  num_sanity_val_steps: 0
