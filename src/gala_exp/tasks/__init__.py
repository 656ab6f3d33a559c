"""The Hydra tasks: one module per task (`conf/task/<name>.yaml` targets `gala_exp.tasks.<name>`)."""
