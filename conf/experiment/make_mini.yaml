# @package _global_
# Make the embedded mini corpus (reused when complete; missing or half-written sources are rebuilt).
# python run.py experiment=make_mini                        -> data/mini/{human,robotiq,gr1,inspire}, corpus.json
# python run.py experiment=make_mini task.force=true task.scale=tiny paths.data_dir=/tmp/gala
defaults:
  - override /task: make_mini
task_name: make_mini
