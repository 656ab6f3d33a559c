# Stage 1 as the paper trains it (App. E-a, Table VI): every switch below is at the paper's value or off. The keys
# are the stage-1 switches the model's parts read (`${recipe.<key>}` in conf/model, conf/codebook, conf/encoder,
# conf/transformer, conf/decoder); recipe=stage1_cpu turns some of them on for the CPU mini corpus.
# conf/config.yaml selects this recipe, so `python run.py` and experiment=stage1_paper train the paper's recipe.
defaults:
  - stage1_schema                      # the stage-1 recipe's keys and types (gala_exp.config.schemas.Stage1Recipe)
  - _self_

motion_tokens: false                   # the encoder reads start and goal tokens only (DESIGN §7)
point_decoder_start_tokens: true       # the point decoder reads the latent and the start cloud's tokens
point_decoder_latent_norm: false       # the latent enters the point decoder's FiLM MLP as it is
cosine_codes: false                    # Euclidean nearest-code lookup (VQ-VAE, as the paper)
dead_code_threshold: 100               # *reading*: steps without use before a code restarts (not given in the paper)
visual_entropy_weight: 0.0             # no code-usage regulariser on the visual codebook (the paper's plain VQ)
geometric_entropy_weight: 0.0          # no code-usage regulariser on the geometric codebook (the paper's plain VQ)
visual_decoder_film: false             # the visual decoder reads the latent through attention only
visual_encoder_frozen: false           # conv_small trains with the model (the paper's DINOv2 is frozen in its own file)
visual_encoder_channels: null          # conv_small's own four stages [32, 64, 128, 128]: patch stride 16
