# Draw every registered embodiment's canonical point cloud at a few joint configurations (and the human hand).
_target_: gala_exp.tasks.show_embodiments.show_embodiments
_partial_: true
names: null                  # null = every registered embodiment that can be built here
num_configs: 4               # joint configurations per embodiment, from open to closed
num_points: 1024             # points per hand (App. A: N = 1024)
seed: ${seed}
out: ${paths.output_dir}/embodiments.png
