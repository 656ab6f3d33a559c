# Stage 2 (App. E-b, Table VII; docs/design.md §10): the geometry-aware VLA co-trained on actions (flow matching) and on a
# frozen stage-1 tokenizer's codes (bridge tokens). CPU default: a tiny random-initialised Qwen2.5-VL + tiny head;
# the authors' model: `model/backbone=qwen2_5_vl_3b model/action_head=released` (local weights, never downloaded).
# Another stage-1 tokenizer: `model/tokenizer=metis` (conf/model/tokenizer/: the zoo entries; OPFA with GALA w/o
# PC's visual codes).
defaults:
  - backbone: tiny                     # model/backbone: tiny (CPU, random init) | qwen2_5_vl_3b (a local directory)
  - action_head: tiny                  # model/action_head: tiny (CPU) | released (docs/design.md §10: 1,078,721,536 params)
  - tokenizer: gala                    # model/tokenizer: gala | gala_wo_pc | opfa | metis | native_kinematics
  - _self_                             # this file's values win

_target_: gala_exp.models.vla.module.VLAModule  # the stage-2 LightningModule
tokenizer:                             # the text tokenizer: the tiny local BPE, or the model directory's own
  _target_: gala_exp.models.vla.tokenizer.load_tokenizer
  path: ${..backbone.path}             # the backbone's local directory (null: $GALA_BACKBONE_PATH when pretrained)
  pretrained: ${..backbone.pretrained} # false: the tiny byte-level BPE built here (deterministic, no download)
# stage1 / visual_stage1: the frozen stage-1 tokenizer whose codes the bridge predicts, and the visual one for a
# tokenizer without a visual latent (OPFA takes GALA w/o PC's): the model/tokenizer group (conf/model/tokenizer/),
# or a checkpoint: model.stage1='{_target_:gala_exp.sources.load_stage1,source:<ckpt>}'
bridge_streams: null                   # null: N and the targets come from model.stage1 (a list here is checked
                                       # against it). *reading*: GALA = 4 visual (K=16) + 4 geometric (K=8) = Table
                                       # VII's 8 supervised tokens, App. E-b's "four" read as four per branch;
                                       # w/o PC 4; METIS / Native 4 + 4 per hand; OPFA 4 (w/o PC) + 8 per hand (goal)
bridge_head: per_codebook              # *reading*: one LN-Linear-GELU-Linear head per codebook (K = its size);
                                       # `single`: the released code's one head of single_codebook_size outputs
single_codebook_size: 128              # the released single head's K (its tokenizer config's default)
loss_weights:
  action: 1.0                          # action loss weight (Table VII: 1.0)
  bridge: 0.1                          # bridge loss weight (Table VII: 0.1)
halve_loss: false                      # *reading*: the released code divides the weighted sum by 2; Table VII does not
tune_all_llm_embedding: false          # only the bridge rows of the embedding train (Table VII: tune bridge embedding)
optimizer:
  _target_: torch.optim.AdamW          # *reading*: AdamW, as stage 1 (App. E-b names the learning rate only)
  _partial_: true                      # the module passes its parameter groups
  lr: 5.0e-5                           # learning rate (Table VII: 5e-5)
  weight_decay: 1.0e-5                 # *reading*: GR00T's fine-tuning default; not given in Table VII
scheduler: null                        # constant learning rate (App. E-b names none)
metadata: null                         # normalisation statistics per embodiment (the data side fills them in)
denoised_validation: true              # validation also runs the 4-step inference: val/denoised_action_mse beside
                                       # the mean-action and copy-the-state baselines; bridge accuracy beside
                                       # the majority code and chance
denoised_validation_every: null        # the inference only at validations whose step is a multiple of this
                                       # (App. E-b: 10,000; experiment=stage2_paper); null: at every validation
code_cache: null                       # a directory: each training pair's stage-1 codes computed once and kept
                                       # there, keyed by the tokenizer's digest (models/vla/code_cache.py); null:
                                       # computed for every batch (the robot clouds' resampling draws anew)
