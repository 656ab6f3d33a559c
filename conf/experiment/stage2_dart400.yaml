# @package _global_
# stage2_dart on twice the disturbed demonstrations: the 200 of make_sim_demos_dart plus 200 more on other layouts
# (the same expert and disturbance, demonstration seed 1), each task one source per set (uniform weighting over the
# eight sources is uniform over the four tasks), every second start frame a training pair so that the codes cost
# what they did for 200 demonstrations (docs/results.md §5.1):
#   python run.py experiment=make_sim_demos_dart                                   # -> data/sim_demos_dart
#   python run.py experiment=make_sim_demos_dart task.seed=1 'task.root=${paths.data_dir}/sim_demos_dart_seed1'
#   python run.py experiment=stage2_dart400                 # 56.6 min on 2 idle cores (codes first: 10.3 min)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (117/200 = 0.585 at App. C's 50 episodes per task, training and evaluation seed 42; every task >= 0.54)
defaults:
  - stage2_dart
task_name: stage2_dart400
paths:
  sim_demos_more: ${paths.data_dir}/sim_demos_dart_seed1
data:
  stride: 2                  # *reading*: 20 fps frames one step apart are near repeats; 400 demonstrations at
                             # stride 2 give the 200's pair count (~60k), so the codes and the 6,000 steps cost the same
  sources:
    PnPCanFromPlateToBin_seed1:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_more}/PnPCanFromPlateToBin
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanFromCuttingboardToPan_seed1:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_more}/PnPCanFromCuttingboardToPan
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanFromPlacematToBasket_seed1:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_more}/PnPCanFromPlacematToBasket
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanToBoxClose_seed1:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_more}/PnPCanToBoxClose
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
