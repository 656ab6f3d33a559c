# OPFA (App. B baseline): a per-frame, per-hand point-cloud VQ autoencoder -- 8 tokens x 128 quantised with the
# K = 8 codebook, flattened to the 1024-d embedding, for left/right x start/goal. It has no transition and no
# visual latent of its own (the probe pairs it with gala_wo_pc's visual latent), so the visual and transformer
# nodes are null; forward/backward weights do not apply (it is trained by Chamfer + VQ on every frame).
# The visual nodes stay in the base's defaults so that a recipe swapping the backbone for every model
# (experiment=stage1_paper: `override /encoder/visual@model.visual_encoder: dinov2`) composes with OPFA too;
# the nulls below remove them again.
defaults:
  - base                                         # the shared model (model/base.yaml)
  - /encoder/points@point_encoder: pointnet      # pointnet | point_transformer (num_tokens 8 = OPFA's 8 codes)
  - override geometry: opfa                      # per-frame point-cloud autoencoder
  - _self_                                       # this file's values win

latent_dim: 128                 # code dimension (App. B: 8 x 128 = 1024)
visual_target_momentum: null    # no visual branch
visual_encoder: null            # no visual latent of its own (App. B): drops the base's entry
visual_codebook: null           # no visual latent of its own
transformer: null               # per-frame autoencoder: no spatio-temporal transformer
visual_decoder: null            # no visual branch
