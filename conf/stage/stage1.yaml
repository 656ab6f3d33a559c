# Stage 1: latent action pretraining (App. E-a, Table VI). Models read optimizer, scheduler and loss weights
# through interpolations (model.optimizer: ${stage.optimizer}, ...), so every model/* trains under one recipe.
# The recipe keys below the loss weights are for the trainer and data configs to read (e.g.
# trainer.gradient_clip_val: ${stage.gradient_clip_val} in experiment/stage1_paper.yaml). The switches a recipe
# turns on or off for this stage are in conf/recipe/stage1_*.yaml.
defaults:
  - stage_schema                # the stage's keys and types (gala_exp.config.schemas.StageConfig)
  - _self_

name: stage1                    # which stage this is
optimizer:
  _target_: torch.optim.AdamW   # Table VI optimizer
  _partial_: true               # the module passes its trainable parameters
  lr: 1.0e-4                    # Table VI learning rate
  weight_decay: 1.0e-2          # Table VI weight decay
scheduler: null                 # constant learning rate (App. E-a names none); a _partial_ LR scheduler otherwise
loss_weights:
  forward: 1.0                  # forward transition start -> goal (Table VI: 1.0)
  backward: 1.0                 # backward transition goal -> start (Table VI: 1.0); 0 skips it
  chamfer: 1.0                  # Chamfer reconstruction coefficient (Table VI: 1.0)
  visual: 1.0                   # visual feature regression (*reading*: not given)
  keypoints: 1.0                # METIS keypoint regression (*reading*)
  native: 1.0                   # Native Kinematics joint regression (*reading*)
  vq: 1.0                       # codebook + commitment terms (*reading*)
  commitment: 0.25              # VQ commitment beta (Table VI: 0.25); read by conf/codebook/vq.yaml
augment:                        # pair-consistent point-cloud augmentation (Table VI), for the data config
  rot_deg: 5.0                  # rotation within +-5 deg about each axis
  scale: [0.97, 1.03]           # isotropic scale range
  trans: 0.01                   # translation within +-0.01 per normalised axis
batch_size: 8                   # per-GPU batch size (Table VI)
num_gpus: 8                     # number of GPUs (Table VI)
effective_batch_size: 64        # 8 x 8 (Table VI)
precision: bf16-mixed           # training precision (Table VI)
gradient_clip_val: 0.1          # gradient-norm clipping (Table VI)
max_steps: 35000                # training steps; results use this checkpoint (Table VI)
callbacks:                      # post-fit checks of this stage, added to the run's callbacks by the fit task
  collapse_checks:              # at the end of fit: does the latent carry the motion? (logged, gala_exp.eval.collapse)
    _target_: gala_exp.callbacks.CollapseChecks
