# @package _global_
# Publish the tokenizer stage 2's bridge reads on the embedded suite: GALA's stage 1 (experiment=stage1_sim: the
# mini corpus plus the simulator's demonstrations, conf/data/mini_sim.yaml — the embedded analogue of Table VIII,
# whose stage-1 corpus includes RoboCasa-GR1), evaluated (evaluator=recon) and written as zoo/gala.sim.*.
# Make the demonstrations first (python run.py experiment=make_sim_demos), then:
#   python run.py experiment=zoo_publish_sim
# Stage 2 reads it with model/tokenizer=gala_sim (experiment=stage2_dart400_sim).
defaults:
  - zoo_publish
  - override /data: mini_sim
  - _self_
task_name: zoo_publish_sim
publish:
  arch: gala
  tag: sim                 # recipe + data: the CPU stage-1 recipe on the mini corpus + the simulator's demonstrations
  description: "Stage-1 gala latent action model trained on the embedded mini corpus plus the embedded GR-1 tabletop demonstrations (CPU recipe)"
