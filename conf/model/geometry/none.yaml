# No geometric stream (GALA w/o PC): the visual latent alone.
_target_: gala_exp.models.latent_action.geometry_variants.NoGeometry  # none: visual only
_partial_: true               # the module supplies the sizes
