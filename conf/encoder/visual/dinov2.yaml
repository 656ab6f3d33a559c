# Frozen DINOv2 ViT from a local official checkpoint; nothing is downloaded. *reading*: experiment=stage1_paper's
# stage-1 backbone. The appendix names no stage-1 visual encoder (App. E-a); App. E-b's frozen visual encoder
# (Table VII: "Tune visual encoder: No") belongs to the stage-2 VLA.
# Needs images whose H and W are multiples of 14 (e.g. data.image_size: [224, 224] -> 16 x 16 patches).
_target_: gala_exp.models.components.visual.DINOv2
arch: vits14                    # vits14 | vitb14 | vitl14 | vitg14, or *_reg for the 4-register checkpoints
weights: ${oc.env:GALA_DINOV2_WEIGHTS,${oc.select:paths.data_dir,data}/weights/dinov2_vits14_pretrain.pth}  # local .pth
random_init: false              # true only in tests (weights: null)
frozen: true                    # *reading*: frozen as stage 2 keeps its VLA's visual encoder (App. E-b)
