# @package _global_
# Stage 2 at the paper's scale on more than one embodiment: Table VII's rule for multi-embodiment training doubles
# the per-device batch and the steps (32 -> 64 per GPU, 20,000 -> 40,000 steps; 8 GPUs: 512 per step). Everything
# else is experiment=stage2_paper. Add the other embodiments' data to data.sources: robot sources with actions
# need one normaliser each (this version normalises one embodiment's actions), action-free sources (human video,
# App. F's co-training) add the bridge loss only.
#   python run.py experiment=stage2_paper_multi model.backbone.path=/path/to/Qwen2.5-VL-3B-Instruct \
#       model.stage1.source=<the stage-1 run>/checkpoints/step0035000.ckpt \
#       +data.sources.human_video='{embodiment: human_hand, root: /data/egodex_lerobot, cameras: {observation.images.ego: 0}}'
defaults:
  - stage2_paper
  - _self_
task_name: stage2_paper_multi
stage:
  multi_embodiment: true
  batch_size: 64                 # Table VII: 2 x 32 per GPU for multi-embodiment training
  max_steps: 40000               # Table VII: 2 x 20,000 steps
  effective_batch_size: 512      # 64 x 8 GPUs
