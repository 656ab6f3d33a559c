# The embedded GR-1 tabletop suite in closed loop (App. C's protocol at a size a 2-core machine finishes in minutes):
# python run.py experiment=eval evaluator=sim_mini policy=scripted      (or policy=random, or evaluator.server.port=N)
# Outputs in <run dir>/sim: episodes.jsonl, per_task.{md,csv}, success.png, videos/<task>/ep000_*.mp4, metrics.json.
_target_: gala_exp.eval.simulation.SimEvaluator
name: sim_mini
tasks:                   # the four tasks stage 2 trains on (evaluator=sim_suite: all of gala_exp.envs.tasks.TASKS)
  - gala_sim/PnPCanFromPlateToBin
  - gala_sim/PnPCanFromCuttingboardToPan
  - gala_sim/PnPCanFromPlacematToBasket
  - gala_sim/PnPCanToBoxClose
episodes: 5              # per task (App. C: 50)
max_steps: 720           # App. C: each episode is limited to 720 simulation steps
action_steps: 16         # *reading* (App. C gives none): GR00T N1.5's 16, the chunk executed whole; N1.6's README: 8
seed: ${seed}            # episode seeds derive from (seed, task, episode): same seed, same layouts
workers: 2               # episode worker processes (0 = in this process)
videos_per_task: 1       # the first episode of each task as mp4 (ego view, captioned); -1: every episode
fps: 20                  # RoboCasa GR-1 data's rate
server: null             # {host: 127.0.0.1, port: 5555, api_token: null, timeout_ms: 15000}: a served policy instead
out_subdir: sim
progress: true           # a progress bar over episodes (stderr)
env:
  _target_: gala_exp.envs.gr1_tabletop.SimEnvFactory
  image_size: 128        # ego view, letterboxed as RoboCasa stores it (content rows 43/256..211/256 of the frame)
  render: true           # false: no camera (no video.ego_view; only for state-only policies such as the expert)
  max_steps: ${..max_steps}
  privileged: false      # true: observations carry state.environment (the privileged control's policies only)
