# The part every stage-1 latent action model shares (not a method of its own): each model/<method>.yaml starts
# from it (`defaults: [base, ...]`), picks its geometric stream from model/geometry/ (the ablation axis) and states
# only what differs. Composing it alone asks for a geometry (`model/geometry` is mandatory here).
# The recipe switches (`${recipe.<key>}`) come from conf/recipe/ (recipe=stage1_paper | stage1_cpu).
defaults:
  - /encoder/visual@visual_encoder: conv_small   # CPU default; dinov2: frozen DINOv2 (*reading*)
  - /codebook@visual_codebook: vq                # visual codebook (size below)
  - /codebook@geometric_codebook: vq             # geometric codebook (size below)
  - /transformer@transformer: spatio_temporal    # the spatio-temporal transformer
  - /decoder/visual@visual_decoder: regression   # start features + latent -> goal features
  - geometry: ???                                # points_shared | none | hand_motion | native | opfa
  - _self_                                       # this file's values win

_target_: gala_exp.models.latent_action.module.LatentActionModule  # the stage-1 LightningModule
latent_dim: 128                 # latent action token dimension (Table VI)
point_encoder: null             # no point clouds; the methods whose geometry reads them add an encoder
visual_target_momentum: 1.0     # targets of a trainable encoder: its frozen initial copy (anti-collapse)
visual_codebook:                # the visual codebook
  num_codes: 16                 # visual codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${recipe.visual_entropy_weight}  # code-usage regulariser
geometric_codebook:             # the geometric codebook (both hands share it)
  num_codes: 8                  # geometric codebook size (Table VI)
  dim: ${..latent_dim}          # codes live in the latent space
  entropy_weight: ${recipe.geometric_entropy_weight}  # code-usage regulariser
num_views: ${data.num_views}    # camera view slots V
num_points: ${data.num_points}  # points per hand N (Table VI: 1024)
num_keypoints: ${data.num_keypoints}  # keypoints per hand K (METIS): the data config's 11 slots
native_dim: ${data.native_dim}            # padded native joint vector length J (Native Kinematics)
num_embodiments: ${data.num_embodiments}  # embodiment ids (Native Kinematics embedding)
optimizer: ${stage.optimizer}   # _partial_ optimizer from the stage (Table VI: AdamW 1e-4, wd 1e-2)
scheduler: ${stage.scheduler}   # optional _partial_ LR scheduler from the stage
loss_weights: ${stage.loss_weights}  # Chamfer 1.0, forward/backward 1.0/1.0, commitment 0.25 (Table VI)
figure_samples: 3               # samples in reconstruction_figure
