# Lightning Trainer on CPU: the embedded default on a laptop or CI.
_target_: pytorch_lightning.Trainer
_partial_: true            # train.py passes callbacks and loggers
default_root_dir: ${paths.output_dir}
accelerator: cpu
devices: 1
strategy: auto
num_nodes: 1
precision: 32-true
max_steps: -1              # -1: bounded by max_epochs
max_epochs: 10
gradient_clip_val: null    # stage configs set Table VI's 0.1
accumulate_grad_batches: 1
val_check_interval: 1.0    # fraction of an epoch, or a step count
check_val_every_n_epoch: 1
log_every_n_steps: 10
limit_train_batches: 1.0
limit_val_batches: 1.0
limit_test_batches: 1.0
num_sanity_val_steps: 0
deterministic: false
detect_anomaly: false
fast_dev_run: false
overfit_batches: 0.0
enable_progress_bar: true
use_distributed_sampler: false  # our samplers shard by rank themselves (data/sampler.py); Lightning must not wrap them
