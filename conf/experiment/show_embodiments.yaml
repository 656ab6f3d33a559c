# @package _global_
# Picture of every embodiment's point cloud (canonical frame) at a few joint configurations.
# python run.py experiment=show_embodiments   -> logs/show_embodiments/runs/<time>/embodiments.png
defaults:
  - override /task: show_embodiments
task_name: show_embodiments
