# The same absolute joint targets every step (default: all zeros, the GR-1 zero pose): a stand-still control and a
# policy for protocol tests. `targets.<part>` is a scalar or one value per joint.
_target_: gala_exp.policies.base.ConstantPolicy
targets: {}
