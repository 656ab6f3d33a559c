# @package model
# gala_wo_pc's stage-1 tokenizer trained with the simulator's frames (zoo entry gala_wo_pc.sim: `python run.py
# experiment=zoo_publish_sim model=gala_wo_pc`, the mini corpus plus the embedded suite's demonstrations), as gala_sim is
# GALA's: App. C's comparison on the embedded suite with every method's codes in its training distribution.
stage1:
  _target_: gala_exp.zoo.load
  name: gala_wo_pc.sim
visual_stage1: null                    # gala_wo_pc has its own visual codes
