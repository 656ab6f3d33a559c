# Locations. GALA_ROOT is set by run.py to the repository root; override any path on the command line.
root_dir: ${oc.env:GALA_ROOT,.}
data_dir: ${paths.root_dir}/data            # the mini corpus and any local datasets
log_dir: ${paths.root_dir}/logs             # run and sweep directories
output_dir: ${hydra:runtime.output_dir}     # this run's directory (metrics.json, checkpoints, pictures)
work_dir: ${hydra:runtime.cwd}
sim_demos: ${paths.data_dir}/sim_demos      # the demonstrations stage 2 reads (experiment=make_sim_demos writes
                                            # them; paths.sim_demos=data/sim_demos_dart for the disturbed ones)
