# The fine-grained motion probe, App. B exactly (eq. 20-22 and the optimisation protocol); *reading* = our choice
# where the appendix is silent (docs/design.md §9). Used by task=probe (gala_exp.tasks.probe) and evaluator=motion_probe.
method: gala               # a registered method (gala_exp.models.methods): which frozen latents are probed
stage1_ckpt: null          # the probed stage-1 Lightning checkpoint (or set zoo=<entry>, or checkpoints.<method>)
stage1_config: null        # its run's composed config; null = <run>/.hydra/config.yaml above the checkpoint
visual_ckpt: null          # OPFA only: GALA w/o PC's checkpoint, whose visual latent OPFA is paired with (App. B)
visual_config: null        # ... and its config (null = found beside it)
checkpoints:               # method -> stage-1 checkpoint path or zoo:<entry>; one slot per registered method (a test checks)
  gala: null
  gala_wo_pc: null
  opfa: null
  metis: null
  native_kinematics: null
seeds: [42, 43, 44]        # App. B: mean and sample std over three fixed seeds (the probe_table sweep's `seed`)
embedding_seed: 42         # *reading*: on-device draws (point resampling) for the cached embeddings, fixed so the
                           # three probe seeds share one cache; the seed varies the probe's init, dropout, sampling
model:                     # eq. 20-21
  _target_: gala_exp.models.probe.module.MotionProbeModule
  _partial_: true          # the probe fills in the streams (from the embeddings), method, state width and optim
  state_dim: 21            # the 21-d current robot state; null = the data's padded width (the mini corpus: 44)
  branch_dim: 256          # each latent stream's branch GELU(W vec(LN(X))) -> 256
  state_hidden: 128        # state branch LN - Linear(21, 128) - GELU
  head_hidden: 256         # head Linear(d_in, 256) - GELU - Dropout - Linear(256, 18)
  out_dim: 18              # [dp (3), dr (3), dq_finger (12)]
  dropout: 0.1
  smooth_l1_beta: 1.0      # *reading*: eq. 22's Smooth-L1 with torch's default beta
optim:
  lr: 1.0e-3               # AdamW
  weight_decay: 1.0e-4
batch_size: 256
max_epochs: 100            # "at most 100 epochs"
patience: 10               # early stopping on the validation loss
callbacks:
  early_stopping:
    _target_: pytorch_lightning.callbacks.EarlyStopping
    monitor: val/loss
    mode: min
    patience: ${probe.patience}
    min_delta: 0.0
  model_checkpoint:        # "select the checkpoint with the lowest validation loss"
    _target_: pytorch_lightning.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: "best-epoch{epoch:03d}"
    auto_insert_metric_name: false
    monitor: val/loss
    mode: min
    save_top_k: 1
    save_last: false
trainer: {}                # extra Trainer arguments for the probe (it always runs on one device)
device: auto               # where the frozen encoders run for the embeddings: auto | cpu | cuda | cuda:1 ...
cache:
  dir: ${paths.log_dir}/probe_cache   # embeddings per (model, data config, split); shared by every probe run
  dtype: float32           # float16 halves the files (OPFA's 4 x 1024-d streams on the paper's 57k samples: ~1 GB)
  refresh: false           # recompute even when a cache file exists (after rewriting a dataset in place)
rerun: false               # recompute even when this run directory already has an ok metrics.json
