# @package _global_
# The debugging base every debug/* file builds on: one short run on the CPU, one device, no logger, the run
# directory under logs/debug/. On its own (`python run.py debug=default`) it trains one epoch.
# python run.py debug=default
defaults:
  - override /logger: none      # nothing to compare a debug run with: no metrics files
task_name: debug
trainer:
  accelerator: cpu              # whatever trainer= says: debugging runs where the code is read
  devices: 1
  max_epochs: 1
