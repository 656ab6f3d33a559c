#!/usr/bin/env bash
# The main job on the embedded default (README): set up the environment if needed, then run it.
# Extra arguments are Hydra overrides, e.g. `bash scripts/main.sh model=metis`.
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$GALA_ROOT"
exec python run.py experiment=stage1 "$@"
