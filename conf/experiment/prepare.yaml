# @package _global_
# A raw release of Table VIII -> what data=gala_mixture reads, on Ray Data (docs/design.md §4b):
#   python run.py experiment=prepare source=hoi4d source.release=/data/HOI4D source.converter.mano_dir=~/mano
#   python run.py experiment=prepare source=hoi4d task.address=auto task.workers=64    # on a Ray cluster
defaults:
  - /source: hoi4d
  - override /task: prepare
task_name: prepare
