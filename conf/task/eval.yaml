# Evaluate a zoo entry (cfg.zoo) or a stage-1 Lightning checkpoint (cfg.ckpt_path) with cfg.evaluator; no training.
_target_: gala_exp.tasks.eval.evaluate
_partial_: true
