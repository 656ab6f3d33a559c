# @package _global_
# experiment=stage2_dart400_sim_bank1 with an exponential moving average of the weights (Lightning's
# WeightAveraging with torch's foreach EMA, decay 0.999: a horizon of ~1,000 of the 6,000 steps; the same average as
# Lightning's EMAWeightAveraging up to rounding, at a quarter of its cost per update: bench/README.md). Validation runs on the average; each
# checkpoint holds the average as its state_dict (what a plain load and the closed loop read) and the weights the
# optimiser trained as current_model_state (`ckpt_weights=current_model_state` evaluates those: the same run
# without the average, so one training measures both):
#   python run.py experiment=stage2_dart400_sim_bank1_ema
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50 ckpt_weights=current_model_state
#   (116/200 = 0.58 at App. C's 50 episodes per task, training and evaluation seed 42, with Lightning's per-tensor
#   EMAWeightAveraging; 58.8 min of training on 2 cores; stage2_dart400_sim: 118/200, not distinguished)
defaults:
  - stage2_dart400_sim_bank1
task_name: stage2_dart400_sim_bank1_ema
callbacks:
  ema:                       # *reading*: diffusion policies are commonly served from an EMA of their weights
    _target_: pytorch_lightning.callbacks.WeightAveraging
    multi_avg_fn:            # e <- lerp(e, w, 1 - decay) over all weights at once (torch._foreach_lerp_)
      _target_: torch.optim.swa_utils.get_ema_multi_avg_fn
      decay: 0.999
