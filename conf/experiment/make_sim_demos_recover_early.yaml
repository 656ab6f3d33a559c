# @package _global_
# make_sim_demos_recover with the knock before the hand reaches the can (steps 24-60; it arrives at ~64), so every
# kept demonstration shows the fall and the top-grasp re-grasp (with 24-120, 45 of 100 were knocked when the hand
# was already at the can and show none: docs/results.md §5.1). Demonstration seed 3: layouts of their own.
#   python run.py experiment=make_sim_demos_recover_early   -> data/sim_demos_recover_early (resumable)
defaults:
  - make_sim_demos_recover
task_name: make_sim_demos_recover_early
task:
  root: ${paths.data_dir}/sim_demos_recover_early
  seed: 3
  knock:
    steps: [24, 60]
