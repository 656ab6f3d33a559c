# @package _global_
# App. C's multi-embodiment rows on the embedded suite: experiment=app_c_sim's job (train, offline, App. C's 50
# episodes per task in closed loop) on experiment=stage2_multi (the mini corpus's other embodiments co-trained
# through the bridge), for GALA and GALA w/o PC — the rows to read beside their GR-1-only rows of app_c_sim.
#   python run.py experiment=app_c_sim_multi        # 2 rows x seed 42; ~4 h a job on 2 cores
# Table alone: python -m gala_exp.eval.tables logs/app_c_sim_multi/sweep
defaults:
  - app_c_sim
  - stage2_multi           # after app_c_sim: the multi-embodiment data, batch and steps win
  - _self_
task_name: app_c_sim_multi
hydra:
  sweep:
    dir: ${paths.log_dir}/app_c_sim_multi/sweep
  sweeper:
    params:
      model/tokenizer: gala_sim,gala_wo_pc_sim
