# Small trainable CNN (the CPU default): images -> (H/16 x W/16) patch tokens with fixed 2D sine-cosine positions.
_target_: gala_exp.models.components.visual.ConvSmall
out_dim: 128                    # token width F (what the visual decoder regresses)
channels: ${recipe.visual_encoder_channels}  # one stride-2 conv stage each; null = [32, 64, 128, 128]: patch stride 16
weights: null                   # optional local state dict of this encoder (strict)
frozen: ${recipe.visual_encoder_frozen}  # false: trained with the model (targets: model.visual_target_momentum);
                                # recipe=stage1_cpu freezes it
