# OPFA (App. B baseline): a per-frame, per-hand point-cloud VQ autoencoder -- 8 tokens x 128 quantised with the
# K = 8 codebook, flattened to the 1024-d embedding, for left/right x start/goal. It has no transition and no
# visual latent of its own (the probe pairs it with gala_wo_pc's visual latent), so the visual and transformer
# nodes are null; forward/backward weights do not apply (it is trained by Chamfer + VQ on every frame).
# The visual encoder entry is in the defaults only so that a recipe swapping the backbone for every model
# (experiment=stage1_paper: `override /encoder/visual@model.visual_encoder: dinov2`) composes with OPFA too;
# `visual_encoder: null` below removes it again.
defaults:
  - /encoder/visual@visual_encoder: conv_small   # removed below (see above)
  - /encoder/points@point_encoder: pointnet      # pointnet | point_transformer (num_tokens 8 = OPFA's 8 codes)
  - /codebook@geometric_codebook: vq             # geometric codebook (size below)
  - _self_                                       # this file's values win

_target_: gala_exp.models.latent_action.module.LatentActionModule  # the stage-1 LightningModule
latent_dim: 128                 # code dimension (App. B: 8 x 128 = 1024)
visual_target_momentum: null    # no visual branch
visual_encoder: null            # no visual latent of its own (App. B): drops the defaults' entry
visual_codebook: null           # no visual latent of its own
geometric_codebook:             # the per-frame codebook (both hands share it)
  num_codes: 8                  # geometric codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${oc.select:anti_collapse.geometric_entropy_weight,0.0}  # code-usage regulariser
transformer: null               # per-frame autoencoder: no spatio-temporal transformer
visual_decoder: null            # no visual branch
geometry:                       # the geometric stream (the ablation axis)
  _target_: gala_exp.models.latent_action.geometry_variants.OPFAGeometry  # opfa
  _partial_: true               # the module supplies the sizes
  hidden: 128                   # folding decoder width
  chunk_size: 256               # Chamfer nearest-neighbour block size (memory bound)
num_views: ${data.num_views}    # camera view slots V (unused: no visual branch; same schema as the others)
num_points: ${data.num_points}  # points per hand N the folding decoder emits (Table VI: 1024)
num_keypoints: ${data.num_keypoints}  # keypoints per hand K (unused here)
native_dim: ${data.native_dim}            # padded native joint vector length J (unused here)
num_embodiments: ${data.num_embodiments}  # embodiment ids (unused here)
optimizer: ${stage.optimizer}   # _partial_ optimizer from the stage (Table VI: AdamW 1e-4, wd 1e-2)
scheduler: ${stage.scheduler}   # optional _partial_ LR scheduler from the stage
loss_weights: ${stage.loss_weights}  # Chamfer 1.0, VQ 1.0, commitment 0.25 (Table VI)
figure_samples: 3               # samples in reconstruction_figure
