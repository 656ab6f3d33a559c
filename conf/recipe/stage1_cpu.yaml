# Stage 1 on the embedded mini corpus on CPU (experiment=stage1, and the zoo's *.mini entries): the paper's recipe
# plus anti-collapse switches that are not in the paper. Each key is listed with what it does and, where it differs
# from recipe=stage1_paper, why (marked "not in the paper").
# Measured on this corpus (val, 2026-12-14): without the switches both codebooks sit on one code and
# pred == shuffled. With them GALA's geometric codes are used (perplexity ~6 of 8) and carry the sample's motion
# (1,000 steps: Chamfer pred 0.016 < shuffled 0.038 < copy 0.039). The visual latent needed two more: a frozen
# ConvSmall (as stage1_paper freezes DINOv2; a trainable one collapses to one code even with FiLM, an entropy term or an
# unquantised latent) and a coarser token grid. At patch stride 16 (6x6 tokens) random-conv feature changes are
# high-dimensional (the top 16 principal components explain 16% of their variance) and the latent stayed 2-4% below
# shuffled codes after 600 steps; at stride 32 (3x3 tokens per view) GALA's visual pred is 10% below shuffled after
# 1,000 steps (0.0210 vs 0.0234; copy 0.0336), and the visual branch costs ~4x less per step, which pays for the
# longer run.
defaults:
  - stage1_schema                      # the stage-1 recipe's keys and types (gala_exp.config.schemas.Stage1Recipe)
  - _self_

motion_tokens: true                    # not in the paper: the encoder also reads LayerNorm(goal - start) tokens
point_decoder_start_tokens: false      # not in the paper: latent + start xyz only, so the goal must come via the latent
point_decoder_latent_norm: true        # not in the paper: LayerNorm the latent before the point decoder's FiLM MLP
cosine_codes: true                     # not in the paper: cosine lookup in both codebooks (sizes, commitment unchanged)
dead_code_threshold: 20                # not in the paper: restart unused codes sooner than 100 (a 1,000 step run)
visual_entropy_weight: 0.0             # as the paper: 0.05 spreads visual codes (perplexity ~14) but pred == shuffled
geometric_entropy_weight: 0.0          # as the paper
visual_decoder_film: false             # as the paper: FiLM every decoder patch from the latent is not needed at 3x3
visual_encoder_frozen: true            # not in the paper: ConvSmall frozen at its (seeded) random init
visual_encoder_channels: [32, 64, 128, 128, 128]  # not in the paper: 5 stride-2 stages, 3x3 tokens per 96x96 view
