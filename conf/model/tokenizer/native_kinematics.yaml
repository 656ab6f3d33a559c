# @package model
# The frozen stage-1 tokenizer whose codes the bridge predicts (App. E-b): zoo entry native_kinematics.mini (App. C compares the
# five methods with everything else fixed: `model/tokenizer=gala|gala_wo_pc|opfa|metis|native_kinematics`).
stage1:
  _target_: gala_exp.zoo.load          # a zoo entry, loaded strictly (`python -m gala_exp.zoo list`)
  name: native_kinematics.mini
visual_stage1: null                    # native_kinematics has its own visual codes (its visual branch)
