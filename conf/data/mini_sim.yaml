# Stage 1 on the mini corpus plus the embedded suite's demonstrations: the embedded analogue of Table VIII, whose
# stage-1 corpus includes RoboCasa-GR1 (the data stage 2 then trains on). The tokenizer zoo entry gala.sim is
# trained on it (experiment=stage1_sim), so stage 2's bridge targets come from a tokenizer that has seen the
# simulator's frames. Make the demonstrations first: python run.py experiment=make_sim_demos.
defaults:
  - mini                   # every key of the mini corpus's config (sizes, splits, augmentation, frame cache)
  - _self_
sources:                   # the four mini sources (from mini.yaml) + one source per simulator task
  sim_plate:               # *reading*: each task one source, drawn as often as each mini source (uniform)
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromPlateToBin
    cameras: {observation.images.ego_view: 0}
  sim_cuttingboard:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromCuttingboardToPan
    cameras: {observation.images.ego_view: 0}
  sim_placemat:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromPlacematToBasket
    cameras: {observation.images.ego_view: 0}
  sim_box:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanToBoxClose
    cameras: {observation.images.ego_view: 0}
