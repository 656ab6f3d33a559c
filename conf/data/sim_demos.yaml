# Stage 2 on the embedded suite's scripted demonstrations (`python run.py experiment=make_sim_demos` writes them:
# LeRobot v2.0, the RoboCasa-GR1 layout, one dataset per task at ${paths.sim_demos}/<task>), uniform over
# tasks as App. E-b weights RoboCasa's. Sizes follow the embedded stage-1 tokenizers (zoo/*.mini: 256 points per
# hand); the ego view is read at its rendered 128x128 and cropped by the stage-2 transform (fractions of the frame).
_target_: gala_exp.data.datamodule.GalaDataModule
stage: stage2              # every source has actions
sources:                   # the embedded suite's tasks (gala_exp.envs.tasks.TASKS), in its order
  PnPCanFromPlateToBin:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromPlateToBin
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPCanFromCuttingboardToPan:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromCuttingboardToPan
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPCanFromPlacematToBasket:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanFromPlacematToBasket
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPCanToBoxClose:
    embodiment: gr1_fourier
    root: ${paths.sim_demos}/PnPCanToBoxClose
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
weighting: uniform         # "uniform sampling weights across tasks" (App. E-b): one source per task
embodiments: ${gala:embodiments}  # the id vocabulary, from the embodiment registry (embodiments.vocabulary())
num_embodiments: ${gala:num_embodiments}  # len(embodiments), for model configs
image_size: [128, 128]     # [H, W]: the demonstrations' render size (the VLA transform crops and resizes)
num_views: 1               # the ego_view camera
num_points: 256            # points per hand cloud, as the embedded stage-1 tokenizers were trained
bank_oversample: 4         # robot banks: 4 x num_points points, N_l ∝ link area (eq. 17); each frame resamples
                           # num_points of them (App. A-b "resample the resulting set"), as human clouds are
                           # resampled from the mesh each frame; 1 = the deterministic bank == N special case
robot_draw: uniform        # how a frame draws its num_points of the bank: uniform (the zoo entries' stream) |
                           # stratified (one of each bank_oversample consecutive points; 7x faster, bench/geometry.py)
native_dim: 12             # padded native joint vector per hand (gr1: 6 actuated values)
num_keypoints: 11          # hand keypoints per hand (wrist, 5 MCP-level joints, 5 fingertips): METIS input
state_dim: 29              # left_arm 7 + left_hand 6 + right_arm 7 + right_hand 6 + waist 3
action_dim: 29             # absolute joint targets, same groups
action_horizon: 16         # absolute action chunk length (docs/design.md §10)
batch_size: 8              # per device (CPU)
num_workers: 1             # DataLoader workers (decoding + resizing)
pin_memory: null           # null: when CUDA is available
persistent_workers: true   # keep workers (and their open video files) across epochs
prefetch_factor: 2         # batches prefetched per worker
seed: ${seed}              # training sampler and on-device draws (resampling, mesh sampling, augmentation)
split_seed: 42             # episode splits: fixed, so runs with seeds 42/43/44 share one split (App. B, E-b)
goal_offset_s: 0.8         # goal frame t+k, k = round(0.8 s * fps): 16 steps at 20 fps, 12 at 15 fps
stride: 1                  # start-frame stride of the training pairs
eval_stride: 1             # ... of the validation/test pairs
val_fraction: 0.01         # 1% of each dataset's episodes for validation (App. E-b)
min_val_episodes: 1        # ... and at least one episode per task
probe_fractions: [43580, 7008, 6884]  # probe train/val/test proportions (App. B)
point_scale: 10.0          # clouds in metres x 10: a hand spans about ±1 (docs/design.md §3)
pair_frame: own            # own: each frame in its own wrist/root frame | start: goal in the start's frame
keypoint_frame: ${oc.select:model.geometry.keypoint_frame,own}  # the model's; start: + keypoints_in_start
augment: null              # stage 2 takes no stage-1 point-cloud augmentation (App. E-b; the datamodule ignores one)
axis_convention: null      # 3x3 fixed axis convention after eq. 16; null = identity
samples_per_epoch: null    # training draws per epoch; null = the training pair count
balance: task              # task | episode | pair balancing inside a source
drop_last: true            # drop the last incomplete training batch
build_if_missing: false    # real datasets are never built: a missing root is an error at setup()
mini_scale: default       # only used by build_if_missing
mini_seed: 0
frame_cache: true          # decode+resize every frame once into a uint8 memmap cache (a small corpus)
frame_cache_dir: ${paths.data_dir}/cache/frames
privileged_key: null       # the privileged control: observation.environment_state (the can's and the receptacle's
                           # centres, metres) appended to the state as the key `environment` (state_dim 35)
stage2:                    # the VLA's view of a batch (gala_exp.processors.stage2)
  video: {}                # GR1VideoTransform defaults: RoboCasa's content rows, 0.95 crop, 224, training jitter
  relative_actions: false  # true: chunks relative to the current joints (action - state per key; *reading*: the
                           # released model predicts absolute targets)
  min_std: 1.0e-6          # an action dimension whose std is below this is only centred, not scaled (a hand that
                           # never closes would otherwise become unit-variance tracking noise to predict)
  stage1_input:            # the frozen stage-1 tokenizer's data contract (zoo/*.mini cards: data.contract)
    image_size: [96, 96]
    num_views: 2
