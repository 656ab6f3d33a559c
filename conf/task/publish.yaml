# Train stage 1 (the fit task), evaluate with cfg.evaluator, publish weights + card to the zoo (cfg.publish).
_target_: gala_exp.tasks.publish.publish
_partial_: true
