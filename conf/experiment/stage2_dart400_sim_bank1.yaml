# @package _global_
# experiment=stage2_dart400_sim with the bridge's targets from a fixed per-link sample of the robot clouds
# (data.bank_oversample=1: the same points on each link in every frame) instead of a fresh resampling draw per
# frame: the same pair's geometric code under two draws agrees in 43% of tokens with the draw, 100% without, and
# consecutive pairs' codes agree in 74% instead of 49% (scripts/diagnostics/bridge_targets.py, docs/results.md
# §5.1). Stage 2 reads the clouds only for the tokenizer, so nothing else changes.
#   python run.py experiment=stage2_dart400_sim_bank1
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
defaults:
  - stage2_dart400_sim
task_name: stage2_dart400_sim_bank1
data:
  bank_oversample: 1         # *reading*: the bridge targets of a pair do not depend on a point-sampling draw
