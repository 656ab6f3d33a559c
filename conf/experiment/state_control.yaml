# @package _global_
# The state-MLP control (docs/results.md §5): behaviour cloning from joints (+ privileged object positions).
#   python run.py experiment=state_control                           -> <run>/state_mlp.pt, metrics.json
#   python run.py experiment=eval evaluator=sim_mini policy=state_mlp policy.path=<run>/state_mlp.pt \
#       evaluator.env.render=false evaluator.env.privileged=true evaluator.videos_per_task=0
#   python run.py experiment=state_control task.privileged=false     # the blind control: joints + instruction
defaults:
  - override /task: state_control
task_name: state_control
