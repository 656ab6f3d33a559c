# gala-exp: the one entry config. `python run.py experiment=<name>` picks a paper table row or a tool;
# every group below can be overridden on the command line (`model=metis trainer=gpu seed=43`).
# Order matters: later entries override earlier ones.
defaults:
  - _self_
  - task: fit              # what run.py does: fit | show_embodiments | make_mini | eval
  - data: mini             # the embedded mixed-embodiment corpus (made on first use)
  - model: gala            # gala | gala_wo_pc | opfa | metis | native_kinematics
  - stage: stage1          # optimiser, loss weights, what is frozen
  - callbacks: default     # checkpointing (atomic, `last.ckpt`), rich progress bar, reconstruction pictures
  - logger: csv            # csv | tensorboard | wandb (offline unless WANDB_MODE says otherwise) | none
  - trainer: cpu           # cpu | gpu | ddp | paper_8gpu
  - paths: default         # where data, logs and outputs go
  - hydra: default         # run/sweep directories
  - experiment: null       # one file per paper table row or tool, e.g. experiment=stage1
  - debug: null            # fdr | overfit | limit: short CPU runs for debugging

seed: 42                   # the paper's seeds are 42, 43, 44 (App. B)
ckpt_path: null            # `last` resumes the run directory's last checkpoint; or a path
test: false                # run trainer.test after fit
zoo: null                  # a zoo entry name (`python -m gala_exp.zoo list`) to evaluate instead of training
torch_threads: null        # intra-op CPU threads for the main process (null: torch's default); DataLoader workers use 1
task_name: train           # names the run directory under logs/; each experiment sets its own
