# @package model
# The frozen stage-1 tokenizer whose codes the bridge predicts (App. E-b): OPFA's per-hand goal-frame codes, with
# GALA w/o PC's visual codes (OPFA has no visual latent; App. B pairs them the same way).
stage1:
  _target_: gala_exp.zoo.load
  name: opfa.mini
visual_stage1:
  _target_: gala_exp.zoo.load
  name: gala_wo_pc.mini
