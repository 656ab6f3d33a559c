# GALA (App. E-a, Table VI): visual latent + one shared bimanual point-cloud latent, forward + backward transitions.
# Ablations (the App. B baselines) swap the geometry node and the encoders it needs: gala_wo_pc | opfa | metis |
# native_kinematics. Paper backbone: `encoder/visual@model.visual_encoder=dinov2`.
defaults:
  - /encoder/visual@visual_encoder: conv_small   # CPU default; dinov2 = the paper's frozen DINOv2
  - /encoder/points@point_encoder: pointnet      # pointnet | point_transformer
  - /codebook@visual_codebook: vq                # visual codebook (size below)
  - /codebook@geometric_codebook: vq             # geometric codebook (size below)
  - /transformer@transformer: spatio_temporal    # the spatio-temporal transformer
  - /decoder/visual@visual_decoder: regression   # start features + latent -> goal features
  - _self_                                       # this file's values win

_target_: gala_exp.models.latent_action.module.LatentActionModule  # the stage-1 LightningModule
latent_dim: 128                 # latent action token dimension (Table VI)
visual_target_momentum: 1.0     # targets of a trainable encoder: its frozen initial copy (anti-collapse)
# Anti-collapse switches (not in the paper): read from a top-level `anti_collapse` node, absent = the paper's
# recipe. conf/experiment/stage1.yaml (the CPU mini run) sets it; stage1_paper does not.
visual_codebook:                # the visual codebook
  num_codes: 16                 # visual codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${oc.select:anti_collapse.visual_entropy_weight,0.0}  # code-usage regulariser
geometric_codebook:             # the geometric codebook (both hands share it)
  num_codes: 8                  # geometric codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${oc.select:anti_collapse.geometric_entropy_weight,0.0}  # code-usage regulariser
geometry:                       # the geometric stream (the ablation axis)
  _target_: gala_exp.models.latent_action.geometry_variants.PointsSharedGeometry  # points_shared
  _partial_: true               # the module supplies the sizes
  hidden: 128                   # point decoder width
  chunk_size: 256               # Chamfer nearest-neighbour block size (memory bound)
  decoder_start_tokens: ${oc.select:anti_collapse.point_decoder_start_tokens,true}  # false: latent + xyz only
  decoder_latent_norm: ${oc.select:anti_collapse.point_decoder_latent_norm,false}  # true: LayerNorm the latent
num_views: ${data.num_views}    # camera view slots V
num_points: ${data.num_points}  # points per hand N (Table VI: 1024)
num_keypoints: ${data.num_keypoints}  # keypoints per hand K (METIS): the data config's 11 slots
native_dim: ${data.native_dim}            # padded native joint vector length J (Native Kinematics)
num_embodiments: ${data.num_embodiments}  # embodiment ids (Native Kinematics embedding)
optimizer: ${stage.optimizer}   # _partial_ optimizer from the stage (Table VI: AdamW 1e-4, wd 1e-2)
scheduler: ${stage.scheduler}   # optional _partial_ LR scheduler from the stage
loss_weights: ${stage.loss_weights}  # Chamfer 1.0, forward/backward 1.0/1.0, commitment 0.25 (Table VI)
figure_samples: 3               # samples in reconstruction_figure
