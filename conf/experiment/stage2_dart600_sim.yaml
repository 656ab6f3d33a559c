# @package _global_
# experiment=stage2_dart400_sim (400 disturbed demonstrations, the bridge reading gala.sim) on three disturbed sets:
# 200 more on other layouts (the same expert and disturbance, demonstration seed 2), every third start frame a
# training pair so that the codes and the 6,000 steps cost what they did for 200 and 400 (docs/results.md §5.1):
#   python run.py experiment=make_sim_demos_dart                                   # -> data/sim_demos_dart
#   python run.py experiment=make_sim_demos_dart task.seed=1 'task.root=${paths.data_dir}/sim_demos_dart_seed1'
#   python run.py experiment=make_sim_demos_dart task.seed=2 'task.root=${paths.data_dir}/sim_demos_dart_seed2'
#   (each with task.tasks=[the four tasks of evaluator=sim_mini]; ~25 min each with 2 workers)
#   python run.py experiment=stage2_dart600_sim
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (132/200 = 0.66 at App. C's 50 episodes per task, training and evaluation seed 42, every task >= 0.56, sampling
#   from x_0 = 0 as below; 104/200 = 0.52 from the released code's x_0 = noise; 47.3 min of training on 2 cores —
#   docs/results.md §5.1)
defaults:
  - stage2_dart400_sim
task_name: stage2_dart600_sim
model:
  action_head:
    inference_noise_scale: 0.0   # *reading*: chunks integrated from x_0 = 0, not from a noise draw — 132/200 against
                                 # 104/200 for the same weights (docs/results.md §5.1); training is unchanged
paths:
  sim_demos_third: ${paths.data_dir}/sim_demos_dart_seed2
data:
  stride: 3                  # *reading*: 600 demonstrations at stride 3 give the 200's and the 400's pair count (~60k)
  sources:
    PnPCanFromPlateToBin_seed2:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_third}/PnPCanFromPlateToBin
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanFromCuttingboardToPan_seed2:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_third}/PnPCanFromCuttingboardToPan
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanFromPlacematToBasket_seed2:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_third}/PnPCanFromPlacematToBasket
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
    PnPCanToBoxClose_seed2:
      embodiment: gr1_fourier
      root: ${paths.sim_demos_third}/PnPCanToBoxClose
      cameras: {observation.images.ego_view: 0}
      state_groups: ${gala:gr1_released_order}
      action_groups: ${gala:gr1_released_order}
