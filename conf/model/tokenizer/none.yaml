# @package model
# No latent actions: the same VLA, data and recipe with the bridge switched off — no bridge tokens, no bridge heads,
# no bridge loss (its weight recorded as 0), no stage-1 tokenizer, so the datamodule builds no stage-1 view. The
# baseline every latent-action method must beat (App. C's comparison; docs/design.md §10).
#   python run.py experiment=stage2_dart400 model/tokenizer=none
stage1: null
visual_stage1: null
latent_actions: false
