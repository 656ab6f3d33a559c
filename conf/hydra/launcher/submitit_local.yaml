# One subprocess per sweep job on this machine, through submitit (hydra-submitit-launcher): the same code path as
# a cluster, handy to test a sweep locally. python run.py experiment=probe_table hydra/launcher=submitit_local
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's pickles and per-job stdout/stderr
timeout_min: 120           # per job
cpus_per_task: null        # null: submitit's default
gpus_per_node: null        # GPUs per job (CUDA_VISIBLE_DEVICES is set for each); the probe needs at most one
tasks_per_node: 1          # one process per job: our jobs are single-device
mem_gb: null
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
