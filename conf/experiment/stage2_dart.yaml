# @package _global_
# The screened recipe (stage2_screen) on the disturbed demonstrations (experiment=make_sim_demos_dart); on twice as
# many it is experiment=stage2_dart400, the best closed-loop result so far (docs/results.md §5.1).
#   python run.py experiment=make_sim_demos_dart             # 200 demonstrations -> data/sim_demos_dart (~40 min)
#   python run.py experiment=stage2_dart                      # 52.5 min on 2 cores (codes cached first: 11.5 min)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (103/200 = 0.515 at App. C's 50 episodes per task, training and evaluation seed 42; every task >= 0.32)
defaults:
  - stage2_screen
task_name: stage2_dart
paths:
  sim_demos: ${paths.data_dir}/sim_demos_dart
