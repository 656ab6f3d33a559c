# @package _global_
# Stage 1 on the mini corpus plus the simulator's demonstrations (conf/data/mini_sim.yaml): the tokenizer stage 2's
# bridge reads on the embedded suite (zoo entry gala.sim: experiment=zoo_publish_sim). Same CPU recipe as
# experiment=stage1; the demonstrations must exist (python run.py experiment=make_sim_demos).
#   python run.py experiment=stage1_sim                  # GALA; model=<method> for the others
defaults:
  - stage1
  - override /data: mini_sim
task_name: stage1_sim
trainer:
  precision: 32-true       # the recipe of the published gala.sim (fp32, as every zoo entry; experiment=stage1
                           # alone takes bf16-mixed where the CPU has it)
