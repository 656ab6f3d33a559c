# Plain CSV metrics in the run directory (the default: no services, nothing leaves the machine).
csv:
  _target_: gala_exp.loggers.ResumableCSVLogger   # Lightning's CSVLogger, keeping the rows before a resume
  save_dir: ${paths.output_dir}
  name: csv
  version: ""
