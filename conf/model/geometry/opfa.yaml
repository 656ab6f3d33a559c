# OPFA: a per-frame, per-hand point-cloud VQ autoencoder with a folding decoder (no transition).
_target_: gala_exp.models.latent_action.geometry_variants.OPFAGeometry  # opfa
_partial_: true               # the module supplies the sizes
hidden: 128                   # folding decoder width
chunk_size: 256               # Chamfer nearest-neighbour block size (memory bound)
