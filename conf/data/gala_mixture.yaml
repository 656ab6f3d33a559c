# Table VIII (App. F): the six stage-1/stage-2 training datasets, weighted by their frame counts. Nothing here is
# downloaded: convert/download each dataset to LeRobot format yourself and point its root at it, either with the
# environment variable named on its line or under ${paths.data_dir}/<name>. Camera keys are those of the public
# LeRobot releases where one exists, otherwise the key your conversion writes (override data.sources.<name>.cameras).
_target_: gala_exp.data.datamodule.GalaDataModule
stage: stage1              # stage1 | probe | stage2
sources:                   # name -> source (gala_exp.data.sources.SourceConfig); `dataset` ids follow this order
  droid:                   # DROID, Franka + Robotiq 2F-85 gripper, 27,044,326 frames; lerobot/droid (v3.0)
    embodiment: robotiq_2f85
    root: ${oc.env:GALA_DROID_ROOT,${paths.data_dir}/droid}
    frames: 27044326
    cameras: {observation.images.exterior_1_left: 0, observation.images.wrist_left: 1}
  egodex:                  # EgoDex, human hands (camera-based variant, WiLoR sidecar), 15,649,158 frames
    embodiment: human_hand
    root: ${oc.env:GALA_EGODEX_ROOT,${paths.data_dir}/egodex}
    frames: 15649158
    cameras: {observation.images.ego_view: 0}
  hoi4d:                   # HOI4D, human hands (camera-based variant, WiLoR sidecar), 891,600 frames
    embodiment: human_hand
    root: ${oc.env:GALA_HOI4D_ROOT,${paths.data_dir}/hoi4d}
    frames: 891600
    cameras: {observation.images.ego_view: 0}
  robocasa_gr1:            # RoboCasa-GR1 teleoperation (GR00T v2.0), Fourier hands, 5,820,277 frames
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}
    frames: 5820277
    cameras: {observation.images.ego_view: 0}
  v2r_robot:               # V2R-Robot, xArm7 + XHand (18-d state; needs GALA_XHAND_URDF), 987,915 frames
    embodiment: xhand
    root: ${oc.env:GALA_V2R_ROBOT_ROOT,${paths.data_dir}/v2r_robot}
    frames: 987915
    cameras: {observation.images.third_view: 0, observation.images.wrist: 1}
  v2r_human:               # V2R-Human, human hands (WiLoR sidecar), 231,727 frames
    embodiment: human_hand
    root: ${oc.env:GALA_V2R_HUMAN_ROOT,${paths.data_dir}/v2r_human}
    frames: 231727
    cameras: {observation.images.third_view: 0}
weighting: frames          # Table VIII frame shares between sources; task- and episode-balanced inside each
embodiments: ${gala:embodiments}  # the id vocabulary, from the embodiment registry (embodiments.vocabulary())
num_embodiments: ${gala:num_embodiments}  # len(embodiments), for model configs
image_size: [224, 224]     # [H, W] every camera is resized to
num_views: 2               # view slots: third-person/exterior 0, wrist 1
num_points: 1024           # points per hand cloud (App. A)
bank_oversample: 4         # robot banks: 4 x num_points points, N_l ∝ link area (eq. 17); each frame resamples
                           # num_points of them (App. A-b "resample the resulting set"), as human clouds are
                           # resampled from the mesh each frame; 1 = the deterministic bank == N special case
robot_draw: uniform        # how a frame draws its num_points of the bank: uniform (the zoo entries' stream) |
                           # stratified (one of each bank_oversample consecutive points; 7x faster, bench/geometry.py)
native_dim: 12             # padded native joint vector per hand (xhand 12, gr1 6, robotiq 1)
num_keypoints: 11          # hand keypoints per hand (wrist, 5 MCP-level joints, 5 fingertips): METIS input
state_dim: 44              # padded proprioception (gr1's 44-d is the widest)
action_dim: 44             # padded action
action_horizon: 16         # absolute action chunk length (docs/design.md §10)
batch_size: 8              # per GPU (Table VI: 8 x 8 GPUs)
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
min_val_episodes: 1        # ... and at least one episode per source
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
build_if_missing: false    # real datasets are never built: a missing root is an error at setup()
mini_scale: default       # only used by build_if_missing
mini_seed: 0
frame_cache: false         # decode+resize every frame once into a uint8 memmap cache (small corpora only: Table VIII's would be terabytes)
frame_cache_dir: null      # where the frame caches live (needed when frame_cache is on)
