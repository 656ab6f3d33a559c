# Stage 1 as the paper trains it (App. E-a, Table VI): every switch below is off (the paper's plain model) or, where
# the appendix says nothing, a *reading* labelled on its line. The keys are the stage-1 switches the model's parts
# read (`${recipe.<key>}` in conf/model, conf/codebook, conf/encoder, conf/transformer, conf/decoder);
# recipe=stage1_cpu turns some of them on for the CPU mini corpus.
# *readings* the appendix does not describe, on in this recipe too: the codebooks' dead-code restart and
# data-dependent init (conf/codebook/vq.yaml `restart`, `init_from_data`, and `dead_code_threshold` below). Nobody
# can run the paper's scale here to justify switching them off, so they stay on, labelled
# (tests/framework/test_reading_labels.py).
# conf/config.yaml selects this recipe, so `python run.py` and experiment=stage1_paper train the paper's recipe.
defaults:
  - stage1_schema                      # the stage-1 recipe's keys and types (gala_exp.config.schemas.Stage1Recipe)
  - _self_

motion_tokens: false                   # the encoder reads start and goal tokens only (docs/design.md §8)
point_decoder_start_tokens: true       # *reading* (docs/design.md §8: decoders predict the goal from the start and the
                                       # latent): the point decoder reads the latent and the start cloud's tokens
point_decoder_latent_norm: false       # the latent enters the point decoder's FiLM MLP as it is
cosine_codes: false                    # Euclidean nearest-code lookup (VQ-VAE, as the paper)
dead_code_threshold: 100               # *reading*: steps without use before a code restarts (the appendix has
                                       # no restart; conf/codebook/vq.yaml `restart: true` is a reading too)
visual_entropy_weight: 0.0             # no code-usage regulariser on the visual codebook (the paper's plain VQ)
geometric_entropy_weight: 0.0          # no code-usage regulariser on the geometric codebook (the paper's plain VQ)
visual_decoder_film: false             # the visual decoder reads the latent through attention only
visual_encoder_frozen: false           # conv_small trains with the model (experiment=stage1_paper's DINOv2, a
                                       # *reading*, is frozen in its own file)
visual_encoder_channels: null          # conv_small's own four stages [32, 64, 128, 128]: patch stride 16
