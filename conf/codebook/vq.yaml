# VQ-VAE codebook: nearest code, straight-through, commitment, dead-code restart. The model sets its size.
# Tables VI/VII give only the sizes (16 / 8), the dimension (128) and the commitment (0.25); every other key is
# the paper's plain VQ-VAE (off / Euclidean) or a *reading*, labelled on its line.
_target_: gala_exp.models.components.quantizer.VectorQuantizer
num_codes: 16                   # K; the model file sets 16 (visual) / 8 (geometric), Table VI
dim: 128                        # code dimension = latent dimension (Table VI); the model file sets ${..latent_dim}
commitment: ${oc.select:stage.loss_weights.commitment,0.25}  # beta, Table VI 0.25 (stage 1 sets it)
dead_code_threshold: ${recipe.dead_code_threshold}  # *reading*: steps without use before a code is re-initialised
                                # (recipe=stage1_paper: 100; recipe=stage1_cpu lowers it)
restart: true                   # *reading*: dead-code restart from current encoder outputs (rank 0's under DDP);
                                # not in the paper, on in every recipe, stage1_paper included
ema: false                      # true: EMA codebook updates instead of the codebook loss (false: the paper's VQ-VAE)
ema_decay: 0.99                 # only with ema: true
init_from_data: true            # *reading*: the first training batch initialises the codes (uniform init fails to
                                # separate); not in the paper, on in every recipe, stage1_paper included
lookup_dim: null                # null: codes looked up in `dim` (the paper). L < dim: factorised codes (Improved VQGAN)
cosine: ${recipe.cosine_codes}  # true: l2-normalised (cosine) lookup (Improved VQGAN); false: Euclidean (the paper,
                                # recipe=stage1_paper); recipe=stage1_cpu turns it on
entropy_weight: 0.0             # > 0: code-usage (entropy) regulariser, not in the paper (0 = the paper's VQ)
entropy_temperature: 0.1        # softmax temperature of its soft assignments over squared distances
