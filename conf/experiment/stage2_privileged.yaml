# @package _global_
# The privileged control (docs/results.md §5): experiment=stage2_screen with the simulator's object positions added
# to the state (the demonstrations' observation.environment_state: the can's and the receptacle's centres), the
# image unchanged. It separates perception from control: what this reaches is the bound for the image policy.
#   python run.py experiment=stage2_privileged
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/last.ckpt evaluator.env.privileged=true
defaults:
  - stage2_screen
task_name: stage2_privileged
data:
  privileged_key: observation.environment_state
  state_dim: 35              # the 29 joints + the 6 privileged values
