# Native Kinematics (App. B baseline): per-hand latent streams (4 x 128 each) from embodiment-native joint vectors
# (padded) plus an embodiment embedding; both hands share the K = 8 geometric codebook. Joint vectors are tokenised
# by the variant (no point encoder).
defaults:
  - base                                         # the shared model (model/base.yaml)
  - override geometry: native                    # native joint vectors per hand
  - _self_                                       # this file's values win
