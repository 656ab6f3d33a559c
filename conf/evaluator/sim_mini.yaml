# App. C's closed-loop protocol on the embedded GR-1 tabletop suite (robosuite 1.5.2, gala_exp.eval.sim.envs).
# instantiate(cfg.evaluator) -> functools.partial(protocol.evaluate, ...): call it as (policy, out_dir=...); it writes
# episodes.jsonl, per_task.{md,csv}, success.png, metrics.json and one ego-view video per task under out_dir.
_target_: gala_exp.eval.sim.protocol.evaluate
_partial_: true
tasks:                     # gala_exp.eval.sim.tasks.TASKS (python -m gala_exp.eval.sim.envs tasks)
  - gala_sim/PnPCanFromPlateToBin
  - gala_sim/PnPCanFromCuttingboardToPan
  - gala_sim/PnPCanFromPlacematToBasket
  - gala_sim/PnPCanToBoxClose
episodes: 5                # per task (App. C: 50 on RoboCasa; a mini suite for CPU budgets)
max_steps: 720             # env steps per episode (App. C)
action_steps: 16           # actions executed per chunk (App. C)
seed: ${seed}              # episode seeds = f(seed, task, episode): layouts identical across policies
workers: 0                 # 0 = in this process; N = N spawned worker processes, one env per task each
videos_per_task: 1         # the first N episodes of each task recorded from video_key
video_key: video.ego_view
fps: 20                    # the env's control frequency
progress: true
env_factory:
  _target_: gala_exp.eval.sim.envs.SimEnvFactory
  image_size: 128          # ego frames image_size x image_size, letterboxed as RoboCasa's (content rows 43/256..211/256)
  render: true             # false: no camera (no video.ego_view; only for state-only policies such as the expert)
  max_steps: ${..max_steps}
