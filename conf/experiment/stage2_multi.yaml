# @package _global_
# Multi-embodiment co-training on the embedded suite (the embedded analogue of the paper's second setting, where
# co-training on many embodiments raises GALA from 55.7% to 68.3% on RoboCasa GR-1): experiment=stage2 — the same
# model, demonstrations, optimisation and sampling — with the mini corpus's four sources mixed in: the human hand,
# the Robotiq gripper, the Inspire hand and the mini GR-1, each co-trained through the bridge alone.
#   python run.py experiment=stage2_multi                       # ~4x experiment=stage2 on 2 cores (~3.2 h)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0012000.ckpt evaluator.episodes=50
#   python run.py experiment=app_c_sim_multi                    # App. C's GALA-multi and GALA w/o PC-multi rows
# *Readings*, each labelled where it is set: the other embodiments train the bridge only (no action chunk read:
# `actions: false`, has_action false — their actions would need heads and normalisers of their own, and the suite
# scores GR-1 alone); the sampling weights (uniform over the sixteen sources: the mini corpus draws 4/16 of the
# samples); their frames uncropped (only GR-1's ego view is letterboxed).
defaults:
  - stage2
  - _self_
task_name: stage2_multi
stage:
  multi_embodiment: true     # App. E-b / Table VII: more than one embodiment doubles the per-device batch and steps
data:
  batch_size: 64             # 2 x experiment=stage2's 32 (Table VII's rule)
  num_views: 2               # the Robotiq source's two cameras (stage 2 reads view 0, the exterior one)
  weighting: uniform         # *reading*: uniform over the sources (12 of GR-1 demonstrations, 4 of the mini corpus)
  stage2:
    video_by_embodiment:     # *reading*: full-frame cameras are not cropped to RoboCasa's letterbox content rows
      human_hand: {content_top: 0.0, content_height: 1.0}
      robotiq_2f85: {content_top: 0.0, content_height: 1.0}
      inspire: {content_top: 0.0, content_height: 1.0}
  sources:
    mini_human:
      embodiment: human_hand
      root: ${paths.data_dir}/mini/human
      cameras: {observation.images.ego_view: 0}
      actions: false         # *reading*: the bridge alone (human video has no actions)
    mini_robotiq:
      embodiment: robotiq_2f85
      root: ${paths.data_dir}/mini/robotiq
      cameras: {observation.images.exterior_1_left: 0, observation.images.wrist_left: 1}
      actions: false         # *reading*: the bridge alone (see the header)
    mini_gr1:
      embodiment: gr1_fourier
      root: ${paths.data_dir}/mini/gr1
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      actions: false         # *reading*: the bridge alone (its tasks are not the suite's; its frames are letterboxed)
    mini_inspire:
      embodiment: inspire
      root: ${paths.data_dir}/mini/inspire
      cameras: {observation.images.front: 0}
      actions: false         # *reading*: the bridge alone (see the header)
trainer:
  max_steps: 12000           # 2 x experiment=stage2's 6,000 (Table VII's rule); the cosine decay follows
