# @package model
# metis's stage-1 tokenizer trained with the simulator's frames (zoo entry metis.sim: `python run.py
# experiment=zoo_publish_sim model=metis`, the mini corpus plus the embedded suite's demonstrations), as gala_sim is
# GALA's: App. C's comparison on the embedded suite with every method's codes in its training distribution.
stage1:
  _target_: gala_exp.zoo.load
  name: metis.sim
visual_stage1: null                    # metis has its own visual codes (its visual branch)
