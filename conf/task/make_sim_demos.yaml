# Scripted demonstrations of the embedded GR-1 suite -> ${root}/<task>/ (LeRobot v2.0, RoboCasa-GR1 modality.json,
# 20 fps, only successful episodes; gala_exp.synth.sim_demos). Resumable; deterministic per seed.
_target_: gala_exp.tasks.make_sim_demos.make_sim_demos_task
_partial_: true
root: ${paths.data_dir}/sim_demos
tasks: null                    # null = every task of the suite; or a list of task ids
episodes_per_task: 50          # kept (successful) demonstrations per task (App. C evaluates 50 per task)
max_attempts_per_task: null    # null = 4 x episodes_per_task expert attempts at most
seed: 0                        # demonstration layouts: a seed stream of their own, not the evaluation's
max_steps: 720                 # App. C's episode limit
action_steps: 16               # the expert answers in chunks of 16, as every policy does
noise: null                    # or ActionNoise settings (experiment=make_sim_demos_dart): disturbed execution
knock: null                    # or Knock settings (experiment=make_sim_demos_recover): the can knocked over once
image_size: 128                # ego view (RoboCasa records 256: image_size=256 for that)
workers: 2                     # processes: expert attempts, then one task's rendering each
progress: true
env:                           # built twice: without a renderer (the expert) and with one (the replay)
  _target_: gala_exp.envs.gr1_tabletop.SimEnvFactory
  _partial_: true
  max_steps: ${..max_steps}
