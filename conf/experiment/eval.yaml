# @package _global_
# Evaluate a zoo entry or a stage-1 checkpoint; metrics go to stdout (a table) and metrics.json. No training.
# python run.py experiment=eval zoo=gala.mini evaluator=recon
# python run.py experiment=eval zoo=metis.mini evaluator=motion_probe
# python run.py experiment=eval ckpt_path=logs/train/runs/<time>/checkpoints/last.ckpt evaluator=recon
# python run.py experiment=eval evaluator=sim_mini policy=scripted   (closed loop, App. C; eval/simulation.py)
defaults:
  - /probe: app_b          # the motion_probe evaluator's settings (App. B); unused by recon
  - /evaluator: recon      # recon | motion_probe | sim_mini (closed loop: measures a policy, not a model)
  - /policy: null          # sim evaluators only: scripted | random | constant | replay
  - override /task: eval
task_name: eval
ckpt_config: null          # ckpt_path only: the run's composed config; null = <run>/.hydra/config.yaml above it
ckpt_weights: state_dict   # a stage-2 ckpt_path only: state_dict (the averaged weights of a run with callbacks.ema) or
                           # current_model_state (the weights it trained)
ckpt_inference:            # a stage-2 ckpt_path only: VLAPolicy's sampling (conf/policy/vla.yaml says what each is)
  num_steps: null          # Euler steps (null: the head's, 4)
  noise_scale: null        # null: the model's action_head.inference_noise_scale; 1 as the released code; 0
                           # integrates from x_0 = 0 (a *reading*)
probe:
  model:
    state_dim: null        # as experiment=probe: the data's width (the mini corpus pads state to 44-d; App. B: 21)
