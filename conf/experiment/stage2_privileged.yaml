# @package _global_
# The privileged control (docs/results.md §5.1): experiment=stage2 — the same model, data, optimisation and sampling —
# with the simulator's object positions added to the state (every demonstration's observation.environment_state: the
# can's and the receptacle's centres, world frame, metres, standardised as every state key is), the image unchanged.
# It separates perception from control: what this reaches bounds what the image policy can get from seeing better.
#   python run.py experiment=stage2_privileged
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt \
#       evaluator.env.privileged=true evaluator.episodes=50
# The same control at the screening recipe: experiment=stage2_screen_privileged.
defaults:
  - stage2
task_name: stage2_privileged
data:
  privileged_key: observation.environment_state
  state_dim: 35              # the 29 joints + the 6 privileged values
