# @package _global_
# Scripted demonstrations with disturbed execution (DART): the executed joint targets of the waist and both arms
# carry a smooth random offset while the recorded actions stay the expert's own targets, so the data holds the
# corrections back to the path and, where a disturbed grasp misses, the expert's re-grasp (ActionNoise in
# gala_exp.synth.sim_demos). The same layouts as make_sim_demos (its seed stream), written beside it:
#   python run.py experiment=make_sim_demos_dart          -> data/sim_demos_dart/<task>/, sim_demos.json
#   python run.py experiment=stage2_screen paths.sim_demos=data/sim_demos_dart
defaults:
  - make_sim_demos
task_name: make_sim_demos_dart
task:
  root: ${paths.data_dir}/sim_demos_dart
  noise:
    std:                     # *reading*: radians; about the tiny VLA's own arm error (0.056 rad, docs/results.md §5.1)
      waist: 0.03
      right_arm: 0.05
      left_arm: 0.05
    knot_steps: 16           # a new offset every chunk, linear in between
    fraction: 1.0            # every attempt disturbed (the labels are the expert's either way)
