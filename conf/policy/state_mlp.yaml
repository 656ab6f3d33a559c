# The state-MLP control (experiment=state_control writes it): joints (+ state.environment) and the instruction in,
# absolute joint-target chunks out (gala_exp.policies.state_mlp). Reads no image: evaluate with
# evaluator.env.render=false (and evaluator.env.privileged=true for the privileged control).
_target_: gala_exp.policies.state_mlp.StateMLPPolicy
_partial_: true
path: ???                  # <run>/state_mlp.pt
