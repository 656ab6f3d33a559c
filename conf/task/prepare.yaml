# A raw release -> LeRobot v3.0 + the hand sidecar (gala_exp.tasks.prepare; the release: conf/source/<name>.yaml)
_target_: gala_exp.tasks.prepare.prepare_task
_partial_: true
engine: ray                # ray: Ray Data actor pool (a local cluster of `workers` CPUs) | local: in this process
workers: 2                 # actors, one CPU (one thread) each
address: null              # a running Ray cluster ("auto", "ray://head:10001"): the same job on many machines
num_gpus_per_worker: 0     # GPU actors (a reconstructor on GPU)
limit: null                # convert only the first N episodes (a dry run)
progress: true
