# PointNet: shared per-point MLP, max-pooled global feature, T attention-pooled tokens per hand cloud.
_target_: gala_exp.models.components.points.PointNetEncoder
out_dim: 128                    # token width
num_tokens: 8                   # tokens per cloud (OPFA quantises exactly these: 8 x 128, App. B)
hidden: [64, 128, 256]          # per-point MLP widths
pooling: max                    # global feature: max | avg | max+avg
num_heads: 4                    # attention pooling heads
