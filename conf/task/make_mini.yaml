# Build (or reuse) the embedded mini corpus: four LeRobot datasets rendered by MuJoCo (human, robotiq, gr1,
# inspire) under ${paths.data_dir}/mini, with corpus.json and contact_sheet.png beside them. Returns per-source
# frames / episodes / tasks / MB / seconds (gala_exp.tasks.make_mini.make_mini_task).
_target_: gala_exp.tasks.make_mini.make_mini_task
_partial_: true
root: ${paths.data_dir}/mini   # where the corpus goes; data=mini reads it from here
seed: 0                        # corpus seed (not the training seed): same seed -> identical arrays and frames
scale: default                 # default (the budgets: >= 32 episodes/source, <= 100 MB, <= 6 min on 2 cores) | tiny
workers: 2                     # rendering processes, one source each
force: false                   # true: rebuild every source even if the corpus is complete
progress: true                 # a progress bar per source
