# @package model
# GALA's stage-1 tokenizer trained with the simulator's frames (zoo entry gala.sim: experiment=zoo_publish_sim, the
# mini corpus plus the embedded suite's demonstrations), so stage 2's bridge codes on the suite's frames are in its
# training distribution (Table VIII: the stage-1 corpus includes the data stage 2 trains on).
stage1:
  _target_: gala_exp.zoo.load
  name: gala.sim
visual_stage1: null
