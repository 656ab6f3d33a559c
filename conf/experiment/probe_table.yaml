# @package _global_
# App. B's ablation table: the probe for every registered method (the paper's five) x seeds 42, 43, 44, then table.md/csv/png in the sweep dir.
# python run.py experiment=probe_table probe.checkpoints.gala=<ckpt> probe.checkpoints.gala_wo_pc=<ckpt> \
#     probe.checkpoints.opfa=<ckpt> probe.checkpoints.metis=<ckpt> probe.checkpoints.native_kinematics=<ckpt>
#   (an entry may be zoo:<name>); add hydra/launcher=submitit_slurm (or submitit_local) to run it through submitit.
# Re-running the same command resumes: jobs whose metrics.json is ok are skipped. Table alone:
# python -m gala_exp.eval.tables logs/probe_table/sweep
defaults:
  - probe                  # this folder's probe.yaml: task, probe group, task_name
  - _self_
task_name: probe_table
hydra:
  mode: MULTIRUN           # no -m needed
  sweep:
    dir: ${paths.log_dir}/probe_table/sweep          # fixed, so a re-run finds the finished jobs
    subdir: ${probe.method}_seed${seed}               # keyed by the job's overrides, not its number
  sweeper:
    params:
      probe.method: ${gala:methods}   # every registered method (gala_exp.models.methods): gala,gala_wo_pc,...
      seed: 42,43,44
  callbacks:
    probe_table:           # writes the table when the sweep ends (gala_exp.eval.tables.TableCallback)
      _target_: gala_exp.eval.tables.TableCallback
      # finger error per unit: rad over revolute joints; gripper opening and prismatic columns only when present
      metrics: [pos_err_m, rot_err_deg, finger_err_rad, gripper_err_opening, finger_err_m]
      ignore: [seed]       # group jobs by their overrides minus the seed
