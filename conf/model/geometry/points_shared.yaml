# GALA's geometric stream: one shared bimanual point-cloud latent with a point decoder (Chamfer).
_target_: gala_exp.models.latent_action.geometry_variants.PointsSharedGeometry  # points_shared
_partial_: true               # the module supplies the sizes
hidden: 128                   # point decoder width
chunk_size: 256               # Chamfer nearest-neighbour block size (memory bound)
decoder_start_tokens: ${recipe.point_decoder_start_tokens}  # false: latent + xyz only
decoder_latent_norm: ${recipe.point_decoder_latent_norm}    # true: LayerNorm the latent
