# @package _global_
# experiment=stage2_dart400_sim (the best recipe: 400 disturbed demonstrations, the bridge reading gala.sim) with the
# recovery demonstrations beside them (experiment=make_sim_demos_recover: 100 more, the can knocked over once in each
# and taken again with the expert's top grasp), a fifth of the training draws (docs/results.md §5.1):
#   python run.py experiment=make_sim_demos_recover        # -> data/sim_demos_recover (needs stage2_dart400's sets too)
#   python run.py experiment=stage2_recover
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (110/200 = 0.55 at App. C's 50 episodes per task, training and evaluation seed 42; 53.4 min of training on 2
#   cores; not better than stage2_dart400_sim's 118/200, and 3 of 63 knocked-over cans recovered)
defaults:
  - stage2_dart400_sim
task_name: stage2_recover
paths:
  sim_demos_recover: ${paths.data_dir}/sim_demos_recover
data:
  weighting: explicit        # *reading*: each of the eight disturbed sources 1, each recovery source 0.5: the
                             # recovery demonstrations are 2 / 10 of the draws, every task a quarter of them
  sources:
    PnPCanFromPlateToBin: {weight: 1.0}
    PnPCanFromPlateToBin_seed1: {weight: 1.0}
    PnPCanFromCuttingboardToPan: {weight: 1.0}
    PnPCanFromCuttingboardToPan_seed1: {weight: 1.0}
    PnPCanFromPlacematToBasket: {weight: 1.0}
    PnPCanFromPlacematToBasket_seed1: {weight: 1.0}
    PnPCanToBoxClose: {weight: 1.0}
    PnPCanToBoxClose_seed1: {weight: 1.0}
    PnPCanFromPlateToBin_recover:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_recover}/PnPCanFromPlateToBin
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
      weight: 0.5
    PnPCanFromCuttingboardToPan_recover:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_recover}/PnPCanFromCuttingboardToPan
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
      weight: 0.5
    PnPCanFromPlacematToBasket_recover:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_recover}/PnPCanFromPlacematToBasket
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
      weight: 0.5
    PnPCanToBoxClose_recover:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_recover}/PnPCanToBoxClose
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
      weight: 0.5
