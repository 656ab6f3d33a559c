# Patch point transformer: FPS centres, kNN patches, mini-PointNet per patch, transformer, T pooled tokens.
_target_: gala_exp.models.components.points.PointTransformerEncoder
out_dim: 128                    # token width (and transformer width)
num_tokens: 8                   # tokens per cloud (OPFA quantises exactly these: 8 x 128, App. B)
num_groups: 32                  # patches (FPS centres) per cloud
group_size: 32                  # nearest points per patch
depth: 2                        # transformer blocks over patches
num_heads: 4                    # attention heads
mlp_ratio: 4.0                  # block MLP width / out_dim
centres: fps                    # fps (deterministic) | random (random centres in training)
hidden: 64                      # mini-PointNet width
