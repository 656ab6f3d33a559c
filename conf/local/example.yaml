# @package _global_
# An example conf/local/default.yaml (copy it there and uncomment what this machine needs; see README.md here).
# Merged after the experiment, before debug; the command line still wins.

# paths:
#   data_dir: /mnt/datasets/gala        # where the datasets and the mini corpus live on this machine
# torch_threads: 8                      # intra-op CPU threads of the main process
# logger:
#   wandb:
#     entity: my-team                   # with logger=wandb
