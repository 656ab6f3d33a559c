# Train the configured model on the configured data with Lightning, then (optionally) test; the run's callbacks
# and the stage's own (stage.callbacks: post-fit checks).
_target_: gala_exp.tasks.fit.fit
_partial_: true
