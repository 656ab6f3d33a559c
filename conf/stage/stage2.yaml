# Stage 2: the geometry-aware VLA (App. E-b, Table VII). The model owns its optimiser and loss weights
# (conf/model/vla.yaml: AdamW lr 5e-5, action 1.0 + bridge 0.1); this file holds the recipe numbers the trainer and
# data configs read, each from Table VII unless labelled.
name: stage2
batch_size: 32                  # per-GPU batch size (Table VII)
num_gpus: 8                     # GPUs (Table VII)
effective_batch_size: 256       # 32 x 8 (Table VII)
max_steps: 20000                # training steps (Table VII)
checkpoint_every: 4000          # steps between checkpoints (Table VII)
precision: bf16-mixed           # *reading*: Table VII names no precision; GR00T-style training runs bf16
validation_every: 200           # steps between standard validations on the 1% split (App. E-b)
denoised_validation_every: 10000  # steps between denoised evaluations on the 0.1% split (App. E-b)
denoised_fraction: 0.001        # the denoised split: 0.1% of each dataset's episodes, seed 42 (App. E-b; *reading*:
                                # episodes, disjoint from the 1% split and from training)
validation_batches: 10          # batches of 32 per evaluation (App. E-b)
validation_samples: 320         # *reading*: "10 batches with a batch size of 32" as 320 samples in total over all
                                # ranks (8 GPUs: 40 each), not 10 batches per rank
multi_embodiment: false         # Table VII's rule for more than one embodiment: double the per-device batch and steps
callbacks: {}                   # no post-fit checks (stage 1's collapse checks read stage-1 latents)
