# Plain CSV metrics in the run directory (the default: no services, nothing leaves the machine).
csv:
  _target_: pytorch_lightning.loggers.CSVLogger
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
