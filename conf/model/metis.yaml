# METIS-style hand motion (App. B baseline): per-hand latent streams (4 x 128 each) from wrist/MCP/fingertip keypoint
# motion; both hands share the K = 8 geometric codebook. Keypoints are tokenised by the variant (no point encoder).
defaults:
  - base                                         # the shared model (model/base.yaml)
  - override geometry: hand_motion               # keypoint motion per hand
  - _self_                                       # this file's values win
