# @package _global_
# Recovery demonstrations: the disturbed execution of make_sim_demos_dart, and in every attempt the can knocked over
# once while the hand comes to it (Knock in gala_exp.synth.sim_demos: a tipping rotation about its base's edge at a
# step drawn in 24-120, towards a drawn heading). The expert sees the can lying and takes it with its top grasp
# (palm down, the fingers across the can's axis), so the data shows the way back from the state a cloned policy
# reaches in most of its failures (docs/results.md §5.1). Demonstration seed 2: layouts of their own.
#   python run.py experiment=make_sim_demos_recover      -> data/sim_demos_recover/<task>/, sim_demos.json
#   python run.py experiment=stage2_recover               # the best recipe with these beside its 400
# (199 attempts for the 100, 28.5 min with 2 workers; 55 show the fall and a re-grasp, the other 45 were knocked
# when the hand was already at the can and the side grasp took it)
defaults:
  - make_sim_demos_dart
task_name: make_sim_demos_recover
task:
  root: ${paths.data_dir}/sim_demos_recover
  seed: 2
  tasks:                     # the four that stage 2 trains on
    - gala_sim/PnPCanFromPlateToBin
    - gala_sim/PnPCanFromCuttingboardToPan
    - gala_sim/PnPCanFromPlacematToBasket
    - gala_sim/PnPCanToBoxClose
  episodes_per_task: 25      # *reading*: a fifth of the training samples with the weights of stage2_recover
  knock:
    fraction: 1.0            # every attempt knocked (only successes are kept: the expert recovers in 49-64% per task)
    steps: [24, 120]         # before and while the hand reaches the can (it arrives at ~64-96)
    spin: 14.0               # rad/s about the base's edge: a standing can falls (10 rocks it back; measured)
