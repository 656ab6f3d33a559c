# @package _global_
# Scripted-expert demonstrations of the embedded GR-1 tabletop suite, LeRobot v2.0 GR00T layout (stage 2's data).
# python run.py experiment=make_sim_demos                           -> data/sim_demos/<task>/, sim_demos.json
# python run.py experiment=make_sim_demos task.episodes_per_task=50 task.image_size=256
defaults:
  - /policy: scripted
  - override /task: make_sim_demos
task_name: make_sim_demos
