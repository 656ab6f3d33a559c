# GALA w/o PC (App. B baseline): the visual latent alone; no geometric stream. OPFA's probe rows pair with this
# model's visual latent (App. B).
defaults:
  - base                                         # the shared model (model/base.yaml)
  - override geometry: none                      # visual only
  - _self_                                       # this file's values win

geometric_codebook: null        # no geometric latent
