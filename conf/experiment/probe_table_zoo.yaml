# @package _global_
# The ablation table from the published zoo entries: experiment=probe_table with every method's stage-1 model taken
# from zoo/<method>.mini (rebuilt by `python run.py experiment=zoo_publish model=<method>`).
# python run.py experiment=probe_table_zoo                                   # 5 methods x seeds 42, 43, 44
# python run.py experiment=probe_table_zoo hydra/launcher=submitit_slurm     # the same sweep on SLURM
defaults:
  - probe_table
  - _self_
probe:
  checkpoints: ${gala:zoo_checkpoints}   # {method: zoo:<method>.mini} for every registered method (OPFA is paired
                                         # with gala_wo_pc.mini's visual latent, App. B)
