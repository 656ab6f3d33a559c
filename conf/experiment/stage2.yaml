# @package _global_
# Stage 2 on the embedded suite: the recipe that succeeds in closed loop (docs/results.md §5.1). The tiny
# Qwen2.5-VL-class VLA with GALA's bridge on gala.sim, trained on 600 disturbed scripted demonstrations (DART) of
# the four tasks of evaluator=sim_mini; its chunks integrated from x_0 = 0. Every choice the appendix does not make
# is labelled *reading* where it is set: stage2_screen (frames, relative chunks, trained vision, head width,
# schedule, batch), stage2_dart (the disturbance), stage2_dart400/600_sim (the data, stride, gala.sim), and the
# sampling in stage2_dart600_sim. The same recipe under its screening name: experiment=stage2_dart600_sim.
#   python run.py experiment=make_sim_demos                    # undisturbed 4 x 50 (gala.sim's stage-1 corpus)
#   python run.py experiment=zoo_publish_sim                   # zoo/gala.sim (shipped: only to republish it)
#   for s in 0 1 2; do python run.py experiment=make_sim_demos_dart task.seed=$s \
#       'task.root=${paths.data_dir}/sim_demos_dart'$([ $s = 0 ] || echo _seed$s) \
#       'task.tasks=[gala_sim/PnPCanFromPlateToBin,gala_sim/PnPCanFromCuttingboardToPan,gala_sim/PnPCanFromPlacematToBasket,gala_sim/PnPCanToBoxClose]'; done
#                                                              # ~25 min each with 2 workers
#   python run.py experiment=stage2                            # 47.3 min on 2 idle cores (seed 42)
#   python run.py experiment=eval evaluator=sim_mini ckpt_path=<run>/checkpoints/step0006000.ckpt evaluator.episodes=50
#   (132/200 = 0.66 at App. C's 50 episodes per task, training and evaluation seed 42, every task >= 0.56; the
#   scripted expert 199/200 and random joint targets 2/200 on the same layouts — docs/results.md §5.1)
#   python -m gala_exp.eval.learning_curve <run>             # success and denoised error per checkpoint
defaults:
  - stage2_dart600_sim
task_name: stage2
