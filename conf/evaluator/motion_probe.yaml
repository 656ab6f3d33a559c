# App. B's fine-grained motion probe on the frozen model (gala_exp.eval.probe, settings: the probe group).
# python run.py experiment=eval zoo=metis.mini evaluator=motion_probe
_target_: gala_exp.eval.evaluate.MotionProbeEvaluator
method: null               # null = the zoo card's arch (gala | gala_wo_pc | opfa | metis | native_kinematics)
visual_partner: null       # OPFA only: GALA w/o PC's model (zoo:<name> or a ckpt); null = zoo:gala_wo_pc.<same tag>
