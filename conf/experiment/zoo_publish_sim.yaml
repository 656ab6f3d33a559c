# @package _global_
# Publish the tokenizer stage 2's bridge reads on the embedded suite: GALA's stage 1 (experiment=stage1_sim: the
# mini corpus plus the simulator's demonstrations, conf/data/mini_sim.yaml — the embedded analogue of Table VIII,
# whose stage-1 corpus includes RoboCasa-GR1), evaluated (evaluator=recon) and written as zoo/gala.sim.*.
# Make the demonstrations first (python run.py experiment=make_sim_demos), then:
#   python run.py experiment=zoo_publish_sim                        # zoo/gala.sim
#   python run.py experiment=zoo_publish_sim model=metis            # zoo/metis.sim (any method: App. C's rows)
# Stage 2 reads it with model/tokenizer=<method>_sim (experiment=stage2_dart400_sim; experiment=app_c_sim).
defaults:
  - zoo_publish
  - override /data: mini_sim
  - _self_
task_name: zoo_publish_sim
publish:
  arch: null               # the model group choice: gala (default) | gala_wo_pc | opfa | metis | native_kinematics
  tag: sim                 # recipe + data: the CPU stage-1 recipe on the mini corpus + the simulator's demonstrations
  description: "Stage-1 {arch} latent action model trained on the embedded mini corpus plus the embedded GR-1 tabletop demonstrations (CPU recipe)"
