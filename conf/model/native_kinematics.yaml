# Native Kinematics (App. B baseline): per-hand latent streams (4 x 128 each) from embodiment-native joint vectors
# (padded) plus an embodiment embedding; both hands share the K = 8 geometric codebook.
defaults:
  - /encoder/visual@visual_encoder: conv_small   # CPU default; dinov2 = the paper's frozen DINOv2
  - /codebook@visual_codebook: vq                # visual codebook (size below)
  - /codebook@geometric_codebook: vq             # geometric codebook (size below)
  - _self_                                       # this file's values win

_target_: gala_exp.models.latent_action.module.LatentActionModule  # the stage-1 LightningModule
latent_dim: 128                 # latent action token dimension (Table VI)
point_encoder: null             # joint vectors are tokenised by the variant
visual_target_momentum: 1.0     # targets of a trainable encoder: its frozen initial copy (anti-collapse)
visual_codebook:                # the visual codebook
  num_codes: 16                 # visual codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${oc.select:anti_collapse.visual_entropy_weight,0.0}  # code-usage regulariser
geometric_codebook:             # the geometric codebook (both hands share it)
  num_codes: 8                  # geometric codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${oc.select:anti_collapse.geometric_entropy_weight,0.0}  # code-usage regulariser
transformer:                    # spatio-temporal transformer over start/goal tokens
  _target_: gala_exp.models.components.transformer.SpatioTemporalTransformer  # learned-query transformer
  dim: ${..latent_dim}          # token width = latent dimension
  depth: 4                      # *reading*: depth not given in the appendix
  num_heads: 4                  # attention heads (head dim 32)
  mlp_ratio: 4.0                # block MLP width / dim
  num_visual_queries: 4         # visual action tokens (Table VI)
  num_geometric_queries: 4      # geometric action tokens (Table VI)
  max_geometric_streams: 2      # room for left/right streams (per-hand variants)
  cross_modal: false            # *reading*: geometric streams do not read image tokens
  motion_tokens: ${oc.select:anti_collapse.motion_tokens,false}  # true: + LayerNorm(goal - start) tokens
visual_decoder:                 # start features + visual latent -> goal features
  _target_: gala_exp.models.components.decoders.VisualDecoder  # regression decoder
  _partial_: true               # the module supplies feature_dim, num_views and dim
  depth: 2                      # decoder blocks
  num_heads: 4                  # attention heads
  mlp_ratio: 4.0                # block MLP width / dim
  loss: mse                     # mse | smooth_l1 against stop-gradient goal features
  film: ${oc.select:anti_collapse.visual_decoder_film,false}  # true: FiLM every patch from LayerNorm(vec(latent))
  num_latent_tokens: ${..transformer.num_visual_queries}  # Q, read by film
geometry:                       # the geometric stream (the ablation axis)
  _target_: gala_exp.models.latent_action.geometry_variants.NativeGeometry  # native
  _partial_: true               # the module supplies the sizes
  hidden: 256                   # tokeniser and decoder width
  tokens_per_frame: 2           # tokens per (frame, hand)
  embodiment_dim: 32            # embodiment embedding width
num_views: ${data.num_views}    # camera view slots V
num_points: ${data.num_points}  # points per hand N (Table VI: 1024)
num_keypoints: ${data.num_keypoints}  # keypoints per hand K (METIS): the data config's 11 slots
native_dim: ${data.native_dim}            # padded native joint vector length J (Native Kinematics)
num_embodiments: ${data.num_embodiments}  # embodiment ids (Native Kinematics embedding)
optimizer: ${stage.optimizer}   # _partial_ optimizer from the stage (Table VI: AdamW 1e-4, wd 1e-2)
scheduler: ${stage.scheduler}   # optional _partial_ LR scheduler from the stage
loss_weights: ${stage.loss_weights}  # Chamfer 1.0, forward/backward 1.0/1.0, commitment 0.25 (Table VI)
figure_samples: 3               # samples in reconstruction_figure
