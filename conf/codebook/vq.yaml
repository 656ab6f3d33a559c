# VQ-VAE codebook: nearest code, straight-through, commitment, dead-code restart. The model sets its size.
_target_: gala_exp.models.components.quantizer.VectorQuantizer
num_codes: 16                   # K; the model file sets 16 (visual) / 8 (geometric), Table VI
dim: 128                        # code dimension = latent dimension (Table VI); the model file sets ${..latent_dim}
commitment: ${oc.select:stage.loss_weights.commitment,0.25}  # beta, Table VI 0.25 (stage 1 sets it)
dead_code_threshold: ${recipe.dead_code_threshold}  # *reading*: steps without use before a code is re-initialised
                                # (recipe=stage1_paper: 100; recipe=stage1_cpu lowers it)
restart: true                   # dead-code restart from current encoder outputs (rank 0's under DDP)
ema: false                      # true: EMA codebook updates instead of the codebook loss
ema_decay: 0.99                 # only with ema: true
init_from_data: true            # first training batch initialises the codes (uniform init fails to separate)
lookup_dim: null                # null: codes looked up in `dim` (the paper). L < dim: factorised codes (Improved VQGAN)
cosine: ${recipe.cosine_codes}  # true: l2-normalised (cosine) lookup (Improved VQGAN); false: Euclidean (the paper,
                                # recipe=stage1_paper); recipe=stage1_cpu turns it on
entropy_weight: 0.0             # > 0: code-usage (entropy) regulariser, not in the paper (0 = the paper's VQ)
entropy_temperature: 0.1        # softmax temperature of its soft assignments over squared distances
