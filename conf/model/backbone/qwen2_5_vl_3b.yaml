# Stage-2 backbone (conf/model/vla.yaml): the authors' (docs/design.md §10): Qwen2.5-VL-3B (3,754,622,976 parameters), weights
# from a local directory: `model.backbone.path=/path/to/Qwen2.5-VL-3B-Instruct` or $GALA_BACKBONE_PATH (config.json,
# *.safetensors, tokenizer.json). Nothing is downloaded; a missing or incomplete directory is one error naming what is
# missing. `model.backbone.pretrained=false` builds the same layout randomly (e.g. to count it on the meta device).
_target_: gala_exp.models.vla.backbone.QwenVLBackbone
_partial_: true                        # the module passes the tokenizer's special-token ids
pretrained: true                       # read the local directory's weights
path: null                             # the local directory (null: $GALA_BACKBONE_PATH)
text:                                  # Qwen2.5-VL-3B's language model (checked against the directory's config)
  vocab_size: 151936
  hidden_size: 2048
  intermediate_size: 11008
  num_hidden_layers: 36                # all 36 layers kept; features = the last hidden state
  num_attention_heads: 16
  num_key_value_heads: 2
  max_position_embeddings: 128000
  rms_norm_eps: 1.0e-6
  rope_parameters: {rope_type: default, rope_theta: 1000000.0, mrope_section: [16, 24, 24]}
vision:                                # Qwen2.5-VL-3B's vision tower
  depth: 32
  hidden_size: 1280
  intermediate_size: 3420
  num_heads: 16
  patch_size: 14
  temporal_patch_size: 2
  spatial_merge_size: 2
  out_hidden_size: 2048
  fullatt_block_indexes: [7, 15, 23, 31]
  window_size: 112
  tokens_per_second: 2
attn_implementation: sdpa              # *reading*: Table VII uses FlashAttention-2 (`flash_attention_2`, needs the
                                       # flash-attn package on GPUs); sdpa computes the same attention
tune_llm: true                         # Table VII: tune LLM
tune_projector: true                   # Table VII: tune multimodal projector (the merger; the released code freezes it)
tune_visual: false                     # Table VII: the visual encoder stays frozen
min_pixels: 3136                       # image processor bounds (Qwen2-VL's defaults)
max_pixels: 1003520
dtype: float32                         # the parameters' (master weights') dtype; the trainer's precision decides
                                       # compute (bf16-mixed: bf16 autocast over fp32 weights)
