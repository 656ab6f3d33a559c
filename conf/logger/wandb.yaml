# Weights & Biases. Offline (files under the run directory, `wandb sync` later) unless the user sets
# WANDB_MODE=online; nothing touches the network by default.
wandb:
  _target_: pytorch_lightning.loggers.WandbLogger
  save_dir: ${paths.output_dir}
  project: gala-exp
  name: ${task_name}
  mode: ${oc.env:WANDB_MODE,offline}
  log_model: false
  tags: []
