# The spatio-temporal transformer of the latent action model (docs/design.md §8): start/goal tokens of every stream in,
# learned visual and geometric query tokens out. Placed at model.transformer by every transition model file
# (`- /transformer@transformer: spatio_temporal`); `..` below is the model node.
_target_: gala_exp.models.components.transformer.SpatioTemporalTransformer  # learned-query transformer
dim: ${..latent_dim}          # token width = latent dimension
depth: 4                      # *reading*: depth not given in the appendix
num_heads: 4                  # attention heads (head dim 32)
mlp_ratio: 4.0                # block MLP width / dim
num_visual_queries: 4         # visual action tokens (Table VI)
num_geometric_queries: 4      # geometric action tokens (Table VI)
max_geometric_streams: 2      # room for left/right streams (per-hand variants)
cross_modal: false            # *reading*: geometric streams do not read image tokens
motion_tokens: ${recipe.motion_tokens}  # true: + LayerNorm(goal - start) tokens
