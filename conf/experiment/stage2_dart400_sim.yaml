# @package _global_
# experiment=stage2_dart400 with the bridge's codes from gala.sim, GALA's stage 1 trained with the simulator's
# frames (experiment=zoo_publish_sim) instead of gala.mini, which never saw one (docs/results.md §5.1):
#   python run.py experiment=zoo_publish_sim                 # zoo/gala.sim (needs experiment=make_sim_demos)
#   python run.py experiment=stage2_dart400_sim              # needs both disturbed sets (stage2_dart400's header)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (118/200 = 0.59 at App. C's 50 episodes per task, training and evaluation seed 42, every task >= 0.38; 56.8 min of
#   training on 2 cores; with gala.mini's codes 117/200: not distinguished)
defaults:
  - stage2_dart400
  - override /model/tokenizer: gala_sim
task_name: stage2_dart400_sim
