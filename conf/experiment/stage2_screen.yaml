# @package _global_
# Stage 2 on the embedded suite, the screening recipe measured in docs/results.md §5 (each change a *reading* of
# the CPU scale, measured there against closed-loop success; experiment=stage2 stays the earlier recipe that
# gala_vla.mini was trained with until a recipe meets the closed-loop goal):
#   python run.py experiment=stage2_screen                    # 42 min with a second run beside it, one thread each
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/last.ckpt evaluator.episodes=10
#   python -m gala_exp.eval.learning_curve <run>             # success and denoised error per checkpoint
defaults:
  - stage2
task_name: stage2_screen
data:
  stage2:
    video: {size: 112}       # *reading*: the resize after the crop; the tiny backbone's tokens scale with its square
                             # (224 -> 64 merged tokens, 112 -> 16): the training step is ~5x cheaper
    relative_actions: true   # *reading*: chunks relative to the current joints (the released model: absolute)
model:
  backbone:
    tune_visual: true        # *reading*: a random-initialised vision tower cannot meaningfully stay frozen
  code_cache: ${paths.output_dir}/code_cache   # each pair's bridge codes once; cached pairs skip the stage-1 view
  scheduler:                 # *reading*: cosine decay to 0 over the run (App. E-b names no schedule)
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
trainer:
  max_steps: 6000
  val_check_interval: 1000
callbacks:
  model_checkpoint:
    every_n_train_steps: 1000
    save_top_k: -1           # every checkpoint, for the learning curve
