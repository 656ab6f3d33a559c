# Visual decoder: start patch features + visual latent -> goal features, regressed against stop-gradient
# encoder features (docs/design.md §8). Placed at model.visual_decoder by the model files with a visual branch
# (`- /decoder/visual@visual_decoder: regression`); `..` below is the model node.
_target_: gala_exp.models.components.decoders.VisualDecoder  # regression decoder
_partial_: true               # the module supplies feature_dim, num_views and dim
depth: 2                      # decoder blocks
num_heads: 4                  # attention heads
mlp_ratio: 4.0                # block MLP width / dim
loss: mse                     # mse | smooth_l1 against stop-gradient goal features
film: ${recipe.visual_decoder_film}  # true: FiLM every patch from LayerNorm(vec(latent))
num_latent_tokens: ${..transformer.num_visual_queries}  # Q, read by film
