# Stage-2 action head (conf/model/vla.yaml): a tiny flow-matching head (the same modules as the released one,
# docs/design.md §10): the CPU default.
_target_: gala_exp.models.vla.action_head.FlowMatchingActionHead
_partial_: true                        # backbone_embedding_dim comes from the backbone
action_dim: 128                        # padded action width (docs/design.md §10)
action_horizon: 16                     # action chunk (App. C: 16 steps)
max_state_dim: 128                     # padded state width
hidden_size: 64                        # DiT output / decoder width
input_embedding_dim: 64                # DiT width = num_heads x head_dim
num_layers: 2                          # one cross- and one self-attention block
num_heads: 4
head_dim: 16
vl_layers: 1
vl_heads: 4
vl_head_dim: 32                        # vl_heads x vl_head_dim = the tiny backbone's 128
max_num_embodiments: 32                # per-embodiment slots (GR1: id 24)
max_seq_len: 1024
num_target_vision_tokens: 0
dropout: 0.2                           # *reading*: GR00T N1.5's config value; the appendix gives none
vl_dropout: 0.2                        # *reading*: as dropout
final_dropout: true
noise_beta_alpha: 1.5                  # t = (s - Beta(1.5, 1)) / s (docs/design.md §10)
noise_beta_beta: 1.0
noise_s: 0.999
num_timestep_buckets: 1000             # bucket = floor(1000 t)
num_inference_timesteps: 4             # Euler steps at inference (docs/design.md §10)
inference_noise_scale: 1.0             # x_0 = scale * noise at inference (1: the released code's draw; 0, a
                                       # *reading*: from x_0 = 0, one chunk per observation)
mask_context: true                     # *reading*: context padding is masked out (GR00T's code attends to it)
category_init_std: null                # *reading*: per-embodiment layers at fan-in std 1/sqrt(in); GR00T's constant
                                       # 0.02 is fan-in at the released widths but 4-8x too small here: the head
                                       # then never beat the mean action in 900 steps on the demonstrations
                                       # (test_the_tiny_head_learns_actions_from_the_state shows the gap)
