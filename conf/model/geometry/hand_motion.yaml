# METIS-style hand motion: per-hand wrist/MCP/fingertip keypoint streams with a keypoint decoder.
_target_: gala_exp.models.latent_action.geometry_variants.HandMotionGeometry  # hand_motion
_partial_: true               # the module supplies the sizes
hidden: 256                   # keypoint decoder width
