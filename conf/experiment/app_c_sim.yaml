# @package _global_
# App. C's comparison at the recipe that succeeds (experiment=stage2): the same VLA, data, optimisation and sampling,
# only the frozen stage-1 tokenizer differs — each of the five methods retrained on the mini corpus plus the
# simulator's demonstrations (zoo <method>.sim, model/tokenizer=<method>_sim) — and a sixth row with no latent
# actions at all (model/tokenizer=none: no bridge tokens, heads or loss), the baseline every method must beat. Each
# job trains, measures offline and runs App. C's 50 episodes per task in closed loop; table.md/csv/png in the sweep
# dir (mean ± sample std over seeds, the pooled Wilson interval), rewritten as each job ends. A killed or stopped
# sweep re-run with the same command reuses every finished job whose inputs are the same (by digest).
#   for m in gala_wo_pc opfa metis native_kinematics; do python run.py experiment=zoo_publish_sim model=$m; done
#                                                   # zoo/<method>.sim (gala.sim ships), ~12 min each on 2 cores
#   python run.py experiment=app_c_sim              # 6 rows x seed 42; ~1 h a job on 2 cores (47 min of training)
#   python run.py experiment=app_c_sim seed=42,43,44 'model/tokenizer=gala_sim,gala_wo_pc_sim,none'
# Table alone (the sweep's own: its metrics from multirun.yaml): python -m gala_exp.eval.tables logs/app_c_sim/sweep
defaults:
  - app_c                  # the job (task stage2_sim), the offline evaluator, sim_mini, the table callback
  - stage2                 # ... on the recipe's model, data, optimisation and sampling (after app_c: they win)
  - _self_
task_name: app_c_sim
evaluator:
  episodes: 50             # App. C: 50 episodes per task
  videos_per_task: 2       # the first two episodes of each task as mp4, to look at
hydra:
  sweep:
    dir: ${paths.log_dir}/app_c_sim/sweep
  sweeper:
    params:
      model/tokenizer: ${gala:methods,sim},none
  callbacks:
    app_c_table:
      metrics: [success_rate_mean, offline/denoised_action_mse, offline/baseline_mean_action_mse,
                offline/baseline_copy_state_mse, offline/bridge_accuracy, offline/bridge_majority_accuracy]
