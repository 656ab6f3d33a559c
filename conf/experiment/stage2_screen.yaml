# @package _global_
# Stage 2 on the embedded suite, the screening recipe measured in docs/results.md §5 (each change a *reading* of
# the CPU scale, measured there against closed-loop success; on the base, experiment=stage2_base; the recipe that
# meets the closed-loop goal, built on this one, is experiment=stage2):
#   python run.py experiment=stage2_screen                    # 52.2 min on 2 idle cores (codes cached first: 10 min)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/last.ckpt evaluator.episodes=50
#   (68/200 = 0.34 at App. C's 50 episodes per task, seed 42; 47.5 min with 2 workers — docs/results.md §5.1)
#   python -m gala_exp.eval.learning_curve <run>             # success and denoised error per checkpoint
# On the disturbed demonstrations (experiment=make_sim_demos_dart) it is experiment=stage2_dart: 103/200 = 0.515.
defaults:
  - stage2_base
task_name: stage2_screen
data:
  batch_size: 32             # *reading*: 4x stage2's 8 (192k samples over 6,000 steps, 3.6 passes); the VLA
                             # underfits the demonstrations (docs/results.md §5.2), so samples move it
  stage2:
    video: {size: 112}       # *reading*: the resize after the crop; the tiny backbone's tokens scale with its square
                             # (224 -> 64 merged tokens, 112 -> 16): the training step is ~5x cheaper
    relative_actions: true   # *reading*: chunks relative to the current joints (the released model: absolute)
model:
  backbone:
    tune_visual: true        # *reading*: a random-initialised vision tower cannot meaningfully stay frozen
  action_head:               # *reading*: the DiT at width 128 (tiny: 64): the head alone fits the chunks at 0.062
    hidden_size: 128         # against 0.098 at equal samples (docs/results.md §5.2), for +24% of a training step
    input_embedding_dim: 128
    num_heads: 8             # x head_dim 16 = 128
  code_cache: ${paths.output_dir}/code_cache   # each pair's bridge codes once; cached pairs skip the stage-1 view
  scheduler:                 # *reading*: cosine decay to 0 over the run (App. E-b names no schedule)
    _target_: torch.optim.lr_scheduler.CosineAnnealingLR
    _partial_: true
    T_max: ${trainer.max_steps}
torch_threads: 2             # one run on both cores
trainer:
  max_steps: 6000
  val_check_interval: 1000
  limit_val_batches: 4       # 128 validation samples, as stage2's 16 batches of 8
callbacks:
  model_checkpoint:
    every_n_train_steps: 1000
    save_top_k: -1           # every checkpoint, for the learning curve
