# Train the configured model on the configured data with Lightning, then (optionally) test.
_target_: gala_exp.train.fit
_partial_: true
