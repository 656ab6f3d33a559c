# @package model
# opfa's stage-1 tokenizer trained with the simulator's frames (zoo entry opfa.sim: `python run.py
# experiment=zoo_publish_sim model=opfa`, the mini corpus plus the embedded suite's demonstrations), with GALA w/o
# PC's visual codes from the same corpus (gala_wo_pc.sim), as opfa pairs them with gala_wo_pc.mini.
stage1:
  _target_: gala_exp.zoo.load
  name: opfa.sim
visual_stage1:
  _target_: gala_exp.zoo.load
  name: gala_wo_pc.sim
