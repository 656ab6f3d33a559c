# Stage 2 (App. E-b): the 24 RoboCasa GR-1 tabletop teleoperation datasets (LeRobot v2.0, GR00T layout), one
# source per task, uniform over tasks. Task ids: tests/artifacts/reference/robocasa_gr1_tabletop_tasks.tsv. Each dataset is
# expected at $GALA_ROBOCASA_GR1_ROOT/<env id without "gr1_unified/" and "_Env"> (default root
# ${paths.data_dir}/robocasa_gr1); symlink or override data.sources.<task>.root where your copy differs.
# GR1ArmsAndWaist: state and action are the arm, hand and waist groups of meta/modality.json (29 of the 44 dims),
# in the authors' released key order (right_arm, right_hand, left_arm, left_hand, waist; the 44-d file is left-first).
_target_: gala_exp.data.datamodule.GalaDataModule
stage: stage2              # stage1 | probe | stage2: stage 2 needs actions from every source
sources:                   # name -> source; container_closing tasks first, then novel_object_transfer (the TSV order)
  PnPBottleToCabinetClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPBottleToCabinetClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPCanToDrawerClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPCanToDrawerClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPCupToDrawerClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPCupToDrawerClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPMilkToMicrowaveClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPMilkToMicrowaveClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPPotatoToMicrowaveClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPPotatoToMicrowaveClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PnPWineToCabinetClose:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PnPWineToCabinetClose_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromCuttingboardToBasketSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromCuttingboardToBasketSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromCuttingboardToCardboardboxSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromCuttingboardToCardboardboxSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromCuttingboardToPanSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromCuttingboardToPanSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromCuttingboardToPotSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromCuttingboardToPotSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromCuttingboardToTieredbasketSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromCuttingboardToTieredbasketSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlacematToBasketSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlacematToBasketSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlacematToBowlSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlacematToBowlSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlacematToPlateSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlacematToPlateSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlacematToTieredshelfSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlacematToTieredshelfSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlateToBowlSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlateToBowlSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlateToCardboardboxSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlateToCardboardboxSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlateToPanSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlateToPanSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromPlateToPlateSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromPlateToPlateSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromTrayToCardboardboxSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromTrayToCardboardboxSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromTrayToPlateSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromTrayToPlateSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromTrayToPotSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromTrayToPotSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromTrayToTieredbasketSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromTrayToTieredbasketSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
  PosttrainPnPNovelFromTrayToTieredshelfSplitA:
    embodiment: gr1_fourier
    root: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}/PosttrainPnPNovelFromTrayToTieredshelfSplitA_GR1ArmsAndWaistFourierHands
    cameras: {observation.images.ego_view: 0}
    state_groups: ${gala:gr1_released_order}   # the released key order (gala_exp.contracts.gr1)
    action_groups: ${gala:gr1_released_order}
weighting: uniform         # "uniform sampling weights across tasks" (App. E-b): one source per task
embodiments: ${gala:embodiments}  # the id vocabulary, from the embodiment registry (embodiments.vocabulary())
num_embodiments: ${gala:num_embodiments}  # len(embodiments), for model configs
image_size: [224, 224]     # [H, W]; the ego_view is recorded at 256x256
num_views: 1               # the ego_view camera
num_points: 1024           # points per hand cloud (App. A), for the frozen stage-1 tokenizer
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
batch_size: 32             # per GPU (Table VII: 32 x 8 GPUs)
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
min_val_episodes: 1        # ... and at least one episode per task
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
