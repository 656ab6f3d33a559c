# Stage-2 action head (conf/model/vla.yaml): the released one (docs/design.md §10): 1,078,721,536 parameters, 314 state-dict
# keys with a 2048-d backbone.
_target_: gala_exp.models.vla.action_head.FlowMatchingActionHead
_partial_: true                        # backbone_embedding_dim comes from the backbone (2048 for Qwen2.5-VL-3B)
action_dim: 128                        # padded action width
action_horizon: 16                     # action chunk
max_state_dim: 128                     # padded state width
hidden_size: 1024                      # DiT output / decoder width
input_embedding_dim: 1536              # DiT width = 32 heads x 48
num_layers: 16                         # even blocks cross-attend to the context, odd blocks self-attend
num_heads: 32
head_dim: 48
vl_layers: 4                           # vl_self_attention blocks
vl_heads: 32
vl_head_dim: 64                        # 32 x 64 = 2048
max_num_embodiments: 32                # per-embodiment slots (GR1: id 24)
max_seq_len: 1024                      # position_embedding rows
num_target_vision_tokens: 0            # future_tokens: Embedding(0, 1536)
dropout: 0.2                           # *reading*: GR00T N1.5's config value; the appendix gives none
vl_dropout: 0.2                        # *reading*: as dropout
final_dropout: true
noise_beta_alpha: 1.5                  # t = (s - Beta(1.5, 1)) / s
noise_beta_beta: 1.0
noise_s: 0.999
num_timestep_buckets: 1000             # bucket = floor(1000 t)
num_inference_timesteps: 4             # 4 Euler steps at t = 0, .25, .5, .75
inference_noise_scale: 1.0             # x_0 = scale * noise at inference (1: the released code's draw; 0, a
                                       # *reading*: from x_0 = 0, one chunk per observation)
mask_context: true                     # *reading*: context padding is masked out (GR00T's code attends to it)
category_init_std: 0.02                # per-embodiment layers' initial weight std (GR00T's constant; ~1/sqrt(fan-in)
                                       # at these widths)
