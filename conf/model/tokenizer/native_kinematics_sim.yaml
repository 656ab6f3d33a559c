# @package model
# native_kinematics's stage-1 tokenizer trained with the simulator's frames (zoo entry native_kinematics.sim: `python run.py
# experiment=zoo_publish_sim model=native_kinematics`, the mini corpus plus the embedded suite's demonstrations), as gala_sim is
# GALA's: App. C's comparison on the embedded suite with every method's codes in its training distribution.
stage1:
  _target_: gala_exp.zoo.load
  name: native_kinematics.sim
visual_stage1: null                    # native_kinematics has its own visual codes (its visual branch)
