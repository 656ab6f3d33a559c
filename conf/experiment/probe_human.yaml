# @package _global_
# The motion probe on human hands, stage 1 fed the true or the reconstructed hands of the same video: App. B's
# probe (a *reading*: App. B probes a robot hand; here the target is the renderer's true right-hand motion, the
# wrist's dp/dr and 12 joint angles, data.motion.human_motion_target) on the mini human source, whose stage-1
# input is its hand sidecar — the true hands (human_hands=truth) or those MediaPipe + the fit reconstruct from its
# frames (human_hands=video; docs/results.md §6). The target is the truth either way: only the hands stage 1 reads
# change. Make the reconstructed copy first (resumable, ~2 min on 2 cores):
#   python -m gala_exp.eval.hands_video data/mini/human --skip-measure \
#       --dataset-out data/mini_video/human     # (--route reproject --dataset-out data/mini_video_reproject/human)
#   python run.py experiment=probe_human            # gala, gala_wo_pc x the 3 sidecars x seeds 42-44 + table
defaults:
  - probe_table_zoo
  - override /data: mini_human
  - _self_
task_name: probe_human
human_hands: truth          # truth | video | video_reproject: the hand sidecar stage 1 reads
human_roots:
  truth: ${paths.data_dir}/mini/human
  video: ${paths.data_dir}/mini_video/human                       # the `lift` route (the converters' default)
  video_reproject: ${paths.data_dir}/mini_video_reproject/human   # ... `reproject`: --route reproject
data:
  build_if_missing: false   # the mini corpus is made by the main job; the video copy by the command above
  sources:
    human:
      root: ${human_roots.${human_hands}}
hydra:
  sweep:
    dir: ${paths.log_dir}/probe_human/sweep
    subdir: ${probe.method}_${human_hands}_seed${seed}
  sweeper:
    params:
      probe.method: gala,gala_wo_pc   # GALA reads the hands; w/o PC does not (its rows must agree: the control)
      human_hands: truth,video,video_reproject
      seed: 42,43,44
  callbacks:
    probe_table:           # the probe's errors beside two predictors that read nothing (eval.probe.constant_baselines)
      metrics: [pos_err_m, rot_err_deg, finger_err_rad, baseline_mean_pos_err_m, baseline_mean_rot_err_deg,
                baseline_mean_finger_err_rad, baseline_zero_finger_err_rad]
