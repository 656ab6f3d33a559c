# @package _global_
# One motion-probe run (App. B): frozen stage-1 latents of one method -> probe -> test errors in metres/deg/rad.
# python run.py experiment=probe probe.method=metis probe.stage1_ckpt=logs/stage1/runs/<time>/checkpoints/last.ckpt
# python run.py experiment=probe probe.method=opfa probe.stage1_ckpt=<opfa.ckpt> probe.visual_ckpt=<gala_wo_pc.ckpt>
defaults:
  - /probe: app_b          # every App. B number (conf/probe/app_b.yaml)
  - override /task: probe
task_name: probe
probe:
  model:
    state_dim: null        # the mini corpus pads state to 44-d (GR-1); App. B's 21-d set: data.state_dim=21 and this 21
