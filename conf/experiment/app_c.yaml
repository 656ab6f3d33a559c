# @package _global_
# App. C's comparison on the embedded suite: the same stage-2 VLA co-trained with each of the five frozen stage-1
# tokenizers (zoo/*.mini), each measured offline and in closed loop, then table.md/csv/png in the sweep dir.
# python run.py experiment=app_c                                    # 5 tokenizers x seed 42 (add seed=42,43,44)
# python run.py experiment=app_c trainer.max_steps=20 evaluator.episodes=1   # a quick look at the plumbing
# Table alone: python -m gala_exp.eval.tables logs/app_c/sweep
defaults:
  - stage2_base            # conf/experiment/stage2_base.yaml: the embedded demonstrations, the tiny VLA, 2,000 steps
  - /evaluator@offline: vla_offline
  - /evaluator: sim_mini
  - override /task: stage2_sim
  - _self_
task_name: app_c
rerun: false               # true: train and evaluate a job even when its run dir holds a result of the same inputs
fit_from: null             # a finished run's last checkpoint of exactly this job's recipe: measured, not trained again
offline:
  max_batches: 16          # 128 validation samples, as the training run's denoised validation
  figure_samples: 4
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/app_c/sweep
    subdir: ${hydra:runtime.choices.model/tokenizer}_seed${seed}
  sweeper:
    params:
      model/tokenizer: ${gala:methods}   # every registered method's stage-1 tokenizer (conf/model/tokenizer/)
  callbacks:
    app_c_table:
      _target_: gala_exp.eval.tables.TableCallback
      metrics: [success_rate_mean, offline/denoised_action_mse, offline/baseline_mean_action_mse,
                offline/baseline_copy_state_mse, offline/bridge_accuracy, offline/bridge_majority_accuracy]
      ignore: [seed]
