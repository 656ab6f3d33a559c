# Train stage 2, evaluate offline (cfg.offline) and in closed loop (cfg.evaluator): one App. C row
# (gala_exp.tasks.stage2_sim; experiment=app_c sweeps the five tokenizers).
_target_: gala_exp.tasks.stage2_sim.run
_partial_: true
