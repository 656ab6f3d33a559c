# GALA (App. E-a, Table VI): visual latent + one shared bimanual point-cloud latent, forward + backward transitions.
# Ablations (the App. B baselines) swap the geometry node (model/geometry=...) and the encoders it needs:
# gala_wo_pc | opfa | metis | native_kinematics. DINOv2 (*reading*): `encoder/visual@model.visual_encoder=dinov2`.
defaults:
  - base                                         # the shared model (model/base.yaml)
  - /encoder/points@point_encoder: pointnet      # pointnet | point_transformer
  - override geometry: points_shared             # one shared bimanual point-cloud latent
  - _self_                                       # this file's values win
