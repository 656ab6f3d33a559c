# @package _global_
# Rebuild a zoo entry: train stage 1 on the mini corpus (the fit task), evaluate it (evaluator=recon), and write
# zoo/<arch>.<tag>.safetensors + zoo/<arch>.<tag>.yaml with the metrics (zoo/README.md lists one command per entry).
# python run.py experiment=zoo_publish model=gala
# python run.py experiment=zoo_publish model=metis trainer=gpu
defaults:
  - stage1                 # the recipe of the entry: experiment=stage1 (mini corpus, CPU, recipe=stage1_cpu)
  - /evaluator: recon      # the metrics the card records
  - override /task: publish
task_name: zoo_publish
trainer:
  precision: 32-true       # every published entry is trained in fp32 (the *.mini and *.sim entries share one
                           # recipe on any CPU, so App. C's rows differ by method only; experiment=stage1 alone
                           # takes bf16-mixed where the CPU has it)
publish:
  arch: null               # null = the model group choice (gala | gala_wo_pc | opfa | metis | native_kinematics)
  tag: mini                # recipe + data: <arch>.mini = stage 1 on the embedded mini corpus
  dataset: null            # null = the data group choice (recorded in the card)
  description: "Stage-1 {arch} latent action model trained on the embedded mini corpus (CPU recipe)"  # {arch}, {tag}
  license: Apache-2.0
  paper: "GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-a, Table VI)"
  notes: null
  url: null                # where a copy of the weights can be fetched by hand (the zoo never downloads)
  hub_id: null
  zoo_dir: ${paths.root_dir}/zoo
  overrides: null          # recorded overrides when not run from the command line; null = the command line's
