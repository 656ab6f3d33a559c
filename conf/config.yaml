# gala-exp: the one entry config. `python run.py experiment=<name>` picks a paper table row or a tool;
# every group below can be overridden on the command line (`model=metis trainer=gpu seed=43`).
# Order matters: later entries override earlier ones.
defaults:
  # typed root keys (seed, ckpt_path, ...): src/gala_exp/config/schemas.py
  - root_schema
  - _self_
  # what run.py does: fit | show_embodiments | make_mini | eval | serve
  - task: fit
  # the embedded mixed-embodiment corpus (made on first use)
  - data: mini
  # gala | gala_wo_pc | opfa | metis | native_kinematics; the ablation axis alone: model/geometry=<variant>
  - model: gala
  # optimiser, loss weights, what is frozen
  - stage: stage1
  # the stage's switches: stage1_paper (the paper) | stage1_cpu (experiment=stage1's anti-collapse switches)
  - recipe: stage1_paper
  # checkpointing (atomic, `last.ckpt`), rich progress bar, reconstruction pictures
  - callbacks: default
  # csv | tensorboard | wandb (offline unless WANDB_MODE says otherwise) | none
  - logger: csv
  # cpu | gpu | ddp | paper_8gpu
  - trainer: cpu
  # where data, logs and outputs go
  - paths: default
  # run/sweep directories
  - hydra: default
  # one file per paper table row or tool, e.g. experiment=stage1
  - experiment: null
  # machine- or user-specific settings in conf/local/default.yaml (untracked; see conf/local/README.md)
  - optional local: default
  # default | fdr | overfit | limit: short CPU runs for debugging
  - debug: null

seed: 42                   # the paper's seeds are 42, 43, 44 (App. B)
ckpt_path: null            # `last` resumes the run directory's last checkpoint; or a path
test: false                # run trainer.test after fit
zoo: null                  # a zoo entry name (`python -m gala_exp.zoo list`) to evaluate instead of training
torch_threads: null        # intra-op CPU threads for the main process (null: torch's default); DataLoader workers use 1
task_name: train           # names the run directory under logs/; each experiment sets its own
