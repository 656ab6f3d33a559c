# The embedded default: the four mini sources (`gala_exp.synth.mini`), built under ${paths.data_dir}/mini on first
# use (about 6 min on 2 cores, with a progress bar). CPU-friendly sizes; stage1_paper sets the paper's values.
_target_: gala_exp.data.datamodule.GalaDataModule
stage: stage1              # stage1 | probe | stage2: which splits, what is required (experiments override it)
sources:                   # name -> source (gala_exp.data.sources.SourceConfig); `dataset` ids follow this order
  human:                   # capsule-hand videos + hand sidecar (stands in for EgoDex / HOI4D / V2R-Human)
    embodiment: human_hand
    root: ${paths.data_dir}/mini/human
    cameras: {observation.images.ego_view: 0}
  robotiq:                 # DROID-like Panda + Robotiq 2F-85, 8-d state, 15 fps
    embodiment: robotiq_2f85
    root: ${paths.data_dir}/mini/robotiq
    cameras: {observation.images.exterior_1_left: 0, observation.images.wrist_left: 1}
  gr1:                     # GR00T v2.0 GR-1 + Fourier hands, 44-d state in the RoboCasa-GR1 layout
    embodiment: gr1_fourier
    root: ${paths.data_dir}/mini/gr1
    cameras: {observation.images.ego_view: 0}
  inspire:                 # the full-pose probe embodiment: 21-d wrist pose + 12 finger joints
    embodiment: inspire
    root: ${paths.data_dir}/mini/inspire
    cameras: {observation.images.front: 0}
weighting: uniform         # frames | uniform | explicit; the mini sources are sized alike, so each is drawn as often
embodiments: ${gala:embodiments}  # the id vocabulary, from the embodiment registry (embodiments.vocabulary())
num_embodiments: ${gala:num_embodiments}  # len(embodiments), for model configs
image_size: [96, 96]       # [H, W] every camera is resized to (the mini renders 128x128)
num_views: 2               # view slots; robotiq fills both, the others slot 0
num_points: 256            # points per hand cloud; the paper's 1,024 (App. A) is set by experiment=stage1_paper
bank_oversample: 4         # robot banks: 4 x num_points points, N_l ∝ link area (eq. 17); each frame resamples
                           # num_points of them (App. A-b "resample the resulting set"), as human clouds are
                           # resampled from the mesh each frame; 1 = the deterministic bank == N special case
robot_draw: uniform        # how a frame draws its num_points of the bank: uniform (the zoo entries' stream) |
                           # stratified (one of each bank_oversample consecutive points; 7x faster, bench/geometry.py)
native_dim: 12             # padded native joint vector per hand (inspire 12, gr1 6, robotiq 1)
num_keypoints: 11          # hand keypoints per hand (wrist, 5 MCP-level joints, 5 fingertips): METIS input
state_dim: 44              # padded proprioception (gr1's 44-d is the widest)
action_dim: 44             # padded action
action_horizon: 16         # absolute action chunk length (docs/design.md §10)
batch_size: 16             # per device
num_workers: 2             # DataLoader workers (decoding + resizing)
pin_memory: null           # null: when CUDA is available
persistent_workers: true   # keep workers (and their open video files) across epochs
prefetch_factor: 2         # batches prefetched per worker
seed: ${seed}              # training sampler and on-device draws (resampling, mesh sampling, augmentation)
split_seed: 42             # episode splits: fixed, so runs with seeds 42/43/44 share one split (App. B, E-b)
goal_offset_s: 0.8         # goal frame t+k, k = round(0.8 s * fps): 16 steps at 20 fps, 12 at 15 fps
stride: 1                  # start-frame stride of the training pairs
eval_stride: 1             # ... of the validation/test pairs
val_fraction: 0.01         # 1% of each dataset's episodes for validation (App. E-b)
min_val_episodes: 2        # ... but at least 2 episodes per source on the mini corpus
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
build_if_missing: true     # build the mini corpus when its roots are missing
mini_scale: default       # default | tiny: the size build_if_missing makes (tests use tiny)
mini_seed: 0              # the corpus generator seed (independent of the training seed)
frame_cache: true          # decode+resize every frame once (~0.3 GB at 96x96, built at first setup): on 2 CPU cores
                           # decoding beside the step is the data stall; the cache holds the decode path's own values
frame_cache_dir: ${paths.data_dir}/cache/frames  # one folder per (source, key); a changed corpus or size rebuilds
