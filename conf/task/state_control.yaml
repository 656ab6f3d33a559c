# The state-MLP behaviour-cloning control (gala_exp.policies.state_mlp): what cloning the demonstrations can reach
# on this protocol without an image or a VLA. Inputs: joints + instruction (+ can and receptacle positions).
_target_: gala_exp.tasks.state_control.state_control
_partial_: true
roots:                         # the demonstrations (python run.py experiment=make_sim_demos)
  - ${paths.sim_demos}/PnPCanFromPlateToBin
  - ${paths.sim_demos}/PnPCanFromCuttingboardToPan
  - ${paths.sim_demos}/PnPCanFromPlacematToBasket
  - ${paths.sim_demos}/PnPCanToBoxClose
out: ${paths.output_dir}/state_mlp.pt
privileged: true               # + observation.environment_state (evaluate with evaluator.env.privileged=true)
relative: true                 # chunks relative to the current joints
horizon: 16                    # the chunk (App. C / GR00T: 16)
steps: 6000                    # AdamW, cosine to 0
batch_size: 256
lr: 1.0e-3
width: 512                     # 3 hidden layers of 512, GELU
depth: 3
seed: ${seed}
threads: 1                     # torch threads (the MLP is small: one is enough)
progress: true
