# Native Kinematics: per-hand embodiment-native joint vectors (padded) plus an embodiment embedding.
_target_: gala_exp.models.latent_action.geometry_variants.NativeGeometry  # native
_partial_: true               # the module supplies the sizes
hidden: 256                   # tokeniser and decoder width
tokens_per_frame: 2           # tokens per (frame, hand)
embodiment_dim: 32            # embodiment embedding width
