# The whole embedded suite in closed loop: sim_mini's protocol on every task of gala_exp.envs.tasks.TASKS (six: the
# four stage 2 trains on, the drawer-closing task and the novel-object transfer with a distractor):
# python run.py experiment=eval evaluator=sim_suite policy=scripted
defaults:
  - sim_mini
name: sim_suite
tasks: null              # every task the env factory lists
