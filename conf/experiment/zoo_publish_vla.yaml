# @package _global_
# Publish the stage-2 VLA zoo entry: train experiment=stage2 (the recipe that succeeds in closed loop: the tiny VLA
# on the disturbed embedded demonstrations with the frozen zoo tokenizer gala.sim), evaluate it offline
# (evaluator=vla_offline) and write zoo/gala_vla.mini.{safetensors,yaml,fingerprint.safetensors}. The card records
# the tokenizer's digest and steps, the embodiment slot, and (in config.resolved.metadata) the normalisation
# statistics; with publish.closed_loop, the closed-loop success per task of that very checkpoint.
# python run.py experiment=zoo_publish_vla
# python run.py experiment=zoo_publish_vla publish.ckpt_path=<a finished experiment=stage2 run>/checkpoints/step0006000.ckpt \
#     publish.closed_loop=<its experiment=eval evaluator=sim_mini ... evaluator.episodes=50 run dir>
# python run.py experiment=zoo_publish_vla model/tokenizer=gala_wo_pc_sim publish.arch=gala_wo_pc_vla
defaults:
  - stage2                 # the recipe of the entry (conf/experiment/stage2.yaml)
  - /evaluator: vla_offline
  - override /task: publish
  - _self_
task_name: zoo_publish
publish:
  arch: gala_vla           # <tokenizer>_vla: the stage-1 method whose codes the bridge predicts
  tag: mini                # the embedded demonstrations + the CPU recipe
  dataset: null            # null = the data group choice (sim_demos)
  description: "Stage-2 VLA (tiny Qwen2.5-VL + flow-matching DiT head) co-trained with the frozen gala.sim tokenizer on 600 disturbed scripted GR-1 tabletop demonstrations of the embedded suite (CPU recipe, experiment=stage2; chunks integrated from x_0 = 0)"
  license: Apache-2.0
  paper: "GALA: geometry-aware latent actions for cross-embodiment VLA pretraining (appendix: App. E-b, Table VII)"
  notes: null
  url: null
  hub_id: null
  zoo_dir: ${paths.root_dir}/zoo
  overrides: null
  ckpt_path: null          # a finished run of exactly this recipe (checked: model, data, trainer, stage, seed) to
                           # publish without training again; the card records that run's git sha
  closed_loop: null        # a finished closed-loop evaluation of ckpt_path's checkpoint (python run.py experiment=eval
                           # evaluator=sim_mini ckpt_path=<it> evaluator.episodes=50): its success per task goes on
                           # the card (n, rate, Wilson interval, evaluation seed, episodes)
