# The motion probe's data (App. B): the paper's V2R XHand probe set, full-pose samples (wrist pose + 12 finger
# joints) that supervise all three target blocks, split at the episode level in the proportions
# 43,580 / 7,008 / 6,884 (train / val / test). Not distributed: put it at $GALA_V2R_PROBE_ROOT (LeRobot format,
# 21-d state [wrist position 3 | 6-D rotation | 12 hand joints]) and set GALA_XHAND_URDF for the hand model.
_target_: gala_exp.data.datamodule.GalaDataModule
stage: probe               # train / val / test in App. B's proportions
sources:                   # name -> source
  v2r_xhand:               # V2R-Robot XHand, full-pose probe recordings
    embodiment: xhand
    root: ${oc.env:GALA_V2R_PROBE_ROOT,${paths.data_dir}/v2r_probe}
    cameras: {observation.images.third_view: 0, observation.images.wrist: 1}
weighting: uniform         # one source
embodiments: ${gala:embodiments}  # the id vocabulary, from the embodiment registry (embodiments.vocabulary())
num_embodiments: ${gala:num_embodiments}  # len(embodiments), for model configs
image_size: [224, 224]     # [H, W] every camera is resized to
num_views: 2               # third view 0, wrist 1 (App. D)
num_points: 1024           # points per hand cloud (App. A)
bank_oversample: 4         # robot banks: 4 x num_points points, N_l ∝ link area (eq. 17); each frame resamples
                           # num_points of them (App. A-b "resample the resulting set"), as human clouds are
                           # resampled from the mesh each frame; 1 = the deterministic bank == N special case
robot_draw: uniform        # how a frame draws its num_points of the bank: uniform (the zoo entries' stream) |
                           # stratified (one of each bank_oversample consecutive points; 7x faster, bench/geometry.py)
native_dim: 12             # the XHand's 12 joints
num_keypoints: 11          # hand keypoints per hand (wrist, 5 MCP-level joints, 5 fingertips): METIS input
state_dim: 21              # the probe's 21-d state (App. B)
action_dim: 21             # padded action (unused by the probe)
action_horizon: 16         # absolute action chunk length (docs/design.md §10)
batch_size: 256            # App. B
num_workers: 8             # DataLoader workers (decoding + resizing)
pin_memory: null           # null: when CUDA is available
persistent_workers: true   # keep workers (and their open video files) across epochs
prefetch_factor: 2         # batches prefetched per worker
seed: ${seed}              # training sampler and on-device draws (resampling, mesh sampling, augmentation)
split_seed: 42             # episode splits: fixed, so runs with seeds 42/43/44 share one split (App. B, E-b)
goal_offset_s: 0.8         # goal frame t+k, k = round(0.8 s * fps): 16 steps at 20 fps, 12 at 15 fps
stride: 1                  # start-frame stride of the training pairs
eval_stride: 1             # ... of the validation/test pairs
val_fraction: 0.01         # 1% of each dataset's episodes for validation (App. E-b)
min_val_episodes: 1        # (stage 1/2 only; the probe uses probe_fractions)
probe_fractions: [43580, 7008, 6884]  # probe train/val/test proportions (App. B)
point_scale: 10.0          # clouds in metres x 10: a hand spans about ±1 (docs/design.md §3)
pair_frame: own            # own: each frame in its own wrist/root frame | start: goal in the start's frame
keypoint_frame: ${oc.select:model.geometry.keypoint_frame,own}  # the model's; start: + keypoints_in_start
augment:                   # pair-consistent point-cloud augmentation, training batches only (Table VI); null disables
  _target_: gala_exp.geometry.augment.PairAugment
  rot_deg: 5.0
  scale: [0.97, 1.03]
  trans: 0.01
axis_convention: null      # 3x3 fixed axis convention after eq. 16; null = identity
samples_per_epoch: null    # training draws per epoch; null = the training pair count
balance: task              # task | episode | pair balancing inside a source
drop_last: true            # drop the last incomplete training batch
build_if_missing: false    # a missing root is an error at setup()
mini_scale: default       # only used by build_if_missing
mini_seed: 0
frame_cache: false         # decode+resize every frame once into a uint8 memmap cache (small corpora only: Table VIII's would be terabytes)
frame_cache_dir: null      # where the frame caches live (needed when frame_cache is on)
