# Stage-2 offline evaluation (gala_exp.eval.vla_offline): the VLA's 4-step inference against the validation chunks
# beside the mean-action and copy-the-state baselines, per-key RMSE in radians, bridge accuracy beside majority and
# chance, and action_chunks.png (predicted vs ground truth). Needs stage-2 data:
#   python run.py experiment=eval evaluator=vla_offline data=sim_demos zoo=gala_vla.mini
#   python run.py experiment=eval evaluator=vla_offline data=sim_demos ckpt_path=<stage-2 run>/checkpoints/last.ckpt
_target_: gala_exp.eval.vla_offline.VLAOfflineEvaluator
split: val                 # the stage-2 datamodule's validation episodes (1% of each task's, at least one)
max_batches: null          # null = the whole split
num_steps: null            # Euler steps; null = the head's (4)
seed: 10000                # batch i's noise from seed + i (the training run's denoised validation uses the same)
figure_samples: 4          # rows of action_chunks.png (0: no picture)
figure_keys: [right_arm, right_hand, left_arm, waist]  # the parts drawn (null: gala_exp.eval.vla_offline.FIGURE_KEYS, the same four)
