"""gala-exp entry point: `python run.py experiment=stage1` (see README and conf/config.yaml)."""

import os
import sys
from pathlib import Path

import hydra
from omegaconf import DictConfig

from gala_exp.config import exit_on_moved_overrides  # importing it registers what conf/ names (schemas, resolver)

os.environ.setdefault("GALA_ROOT", str(Path(__file__).resolve().parent))


@hydra.main(version_base="1.3", config_path="conf", config_name="config")
def main(cfg: DictConfig) -> dict:
    from gala_exp.tasks import main as run

    return run(cfg)


if __name__ == "__main__":
    exit_on_moved_overrides(sys.argv[1:])  # before Hydra, which would reject an old key without naming the new one
    main()
