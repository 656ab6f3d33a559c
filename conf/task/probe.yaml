# Train and test App. B's motion probe on a frozen stage-1 model's cached embeddings (settings: the probe group).
_target_: gala_exp.tasks.probe.probe
_partial_: true
