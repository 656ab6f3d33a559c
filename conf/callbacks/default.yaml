# Checkpoints (Lightning writes to a temporary file and renames it, so a crash never leaves half a file),
# a rich progress bar, and a learning-rate monitor.
model_checkpoint:
  _target_: pytorch_lightning.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  filename: "step{step:07d}"
  auto_insert_metric_name: false
  save_last: true          # `ckpt_path=last` resumes from here
  save_top_k: 1
  monitor: null            # stage configs may set a validation metric
  every_n_train_steps: null
rich_progress_bar:
  _target_: pytorch_lightning.callbacks.RichProgressBar
lr_monitor:
  _target_: pytorch_lightning.callbacks.LearningRateMonitor
  logging_interval: step
reconstruction_figure:     # recon.png after each validation: a row per sample, titled with its source and
                           # embodiment (names from the datamodule); start | goal | prediction per hand
  _target_: gala_exp.callbacks.ReconstructionFigure
  dirpath: ${paths.output_dir}
