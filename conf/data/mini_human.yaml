# The mini corpus's human source alone, its pairs given a motion target by the renderer's true poses
# (motion_truth: meta/procedural_hand_pose.npz, gala_exp.data.motion.human_motion_target): the probe on human hands
# (experiment=probe_human). Everything else as conf/data/mini.yaml; its other sources are left out (null).
defaults:
  - mini
  - _self_
stage: probe
sources:
  human:
    motion_truth: meta/procedural_hand_pose.npz
  robotiq: null
  gr1: null
  inspire: null
