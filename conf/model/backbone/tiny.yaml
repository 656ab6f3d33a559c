# Stage-2 backbone (conf/model/vla.yaml): a tiny random-initialised Qwen2.5-VL (the 3B's classes), the CPU default.
# Its vocabulary covers the tiny BPE tokenizer (conf/model/vla.yaml `tokenizer`) and the bridge tokens; its token ids
# are the tokenizer's.
_target_: gala_exp.models.vla.backbone.QwenVLBackbone
_partial_: true                        # the module passes the tokenizer's special-token ids
pretrained: false                      # random initialisation from the sizes below
path: null                             # no local directory
text:                                  # language model (Qwen2_5_VLTextConfig keys)
  vocab_size: 1024                     # >= the tiny tokenizer (510 ids) + the bridge tokens
  hidden_size: 128
  intermediate_size: 256
  num_hidden_layers: 2
  num_attention_heads: 4
  num_key_value_heads: 2
  max_position_embeddings: 4096
  rms_norm_eps: 1.0e-6
  rope_parameters: {rope_type: default, rope_theta: 1000000.0, mrope_section: [4, 6, 6]}  # sums to head_dim / 2
vision:                                # vision tower (Qwen2_5_VLVisionConfig keys)
  depth: 2
  hidden_size: 64
  intermediate_size: 128
  num_heads: 4
  patch_size: 14                       # Qwen's patch: 224 x 224 -> a [1, 16, 16] grid -> 64 merged tokens
  temporal_patch_size: 2
  spatial_merge_size: 2
  out_hidden_size: 128                 # = text.hidden_size
  fullatt_block_indexes: [1]
  window_size: 112
  tokens_per_second: 2
attn_implementation: sdpa              # torch's scaled-dot-product attention (CPU)
tune_llm: true                         # Table VII: tune LLM
tune_projector: true                   # Table VII: tune multimodal projector (the merger)
tune_visual: false                     # Table VII: the visual encoder stays frozen
min_pixels: 3136                       # image processor bounds (56 x 56 .. 28 x 28 x 1280 pixels)
max_pixels: 1003520
dtype: float32                         # parameter dtype of pretrained weights
