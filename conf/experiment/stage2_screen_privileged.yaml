# @package _global_
# The privileged control at the screening recipe (docs/results.md §5.1, 1/40): experiment=stage2_screen with the
# simulator's object positions added to the state (the demonstrations' observation.environment_state: the can's and
# the receptacle's centres), the image unchanged. The control at the recipe that succeeds: experiment=stage2_privileged.
#   python run.py experiment=stage2_screen_privileged
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/last.ckpt evaluator.env.privileged=true
defaults:
  - stage2_screen
task_name: stage2_screen_privileged
data:
  privileged_key: observation.environment_state
  state_dim: 35              # the 29 joints + the 6 privileged values
