# One SLURM job (array task) per sweep job, through submitit (hydra-submitit-launcher).
# python run.py experiment=probe_table hydra/launcher=submitit_slurm hydra.launcher.partition=<partition>
# Stage-1/2 at scale: one job per run, 8 GPUs per node (trainer=paper_8gpu hydra.launcher.gpus_per_node=8
# hydra.launcher.tasks_per_node=8; Lightning reads SLURM's environment for DDP).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j   # submitit's pickles and per-job logs (%j = the SLURM job id)
timeout_min: 240           # wall time per job (minutes)
cpus_per_task: 8           # data workers + the main process
gpus_per_node: 1           # the probe and single-GPU runs; 8 for trainer=paper_8gpu
tasks_per_node: 1          # processes per node: match gpus_per_node for multi-GPU DDP
mem_gb: 64
nodes: 1
name: ${hydra.job.name}
stderr_to_stdout: false
partition: null            # the cluster's partition (required by most clusters)
qos: null
comment: null
constraint: null           # e.g. a GPU type: "a100|h100"
exclude: null
gres: null                 # set instead of gpus_per_node where the cluster asks for --gres=gpu:N
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120        # SIGUSR1 this long before the time limit
max_num_timeout: 0         # resubmissions after a timeout (a probe sweep resumes by skipping finished jobs anyway)
additional_parameters: {}  # any other sbatch option, e.g. {mail-user: me@lab.org, mail-type: END}
array_parallelism: 256     # jobs of the array running at once
setup: null                # shell lines run before srun, e.g. ["source .venv/bin/activate"]
