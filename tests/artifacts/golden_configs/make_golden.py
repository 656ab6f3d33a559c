"""Golden resolved configs: the five models under the default, stage1, stage1_paper and zoo_publish experiments.

They were written from commit 6eec5d8, the last commit before the house redesign, and pin what that pure
refactor must keep: every resolved value a run reads. `tests/framework/test_golden_configs.py` composes the same
command lines with today's tree and compares them with these files, through the one documented list of renames
(`RENAMED` there).

When to regenerate: only when a change is meant to alter a resolved value (say so in the commit), never to make the
test pass after a refactor.

    python tests/artifacts/golden_configs/make_golden.py      # rewrites the *.json files beside this script
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # tests/ (gala_testing)

from gala_testing import REPO, compose_config  # noqa: E402

EXPERIMENTS = ("default", "stage1", "stage1_paper", "zoo_publish")
MODELS = ("gala", "gala_wo_pc", "opfa", "metis", "native_kinematics")
REPO_TOKEN = "<REPO>"
TMP_TOKEN = "<TMP>"


def overrides(experiment: str, model: str) -> list[str]:
    """The command line of one golden entry (`python run.py [experiment=X] model=Y`)."""
    return ([] if experiment == "default" else [f"experiment={experiment}"]) + [f"model={model}"]


def _scrub(value, repo: str, tmp: str):
    if isinstance(value, dict):
        return {k: _scrub(v, repo, tmp) for k, v in value.items()}
    if isinstance(value, list):
        return [_scrub(v, repo, tmp) for v in value]
    if isinstance(value, str):
        return value.replace(tmp, TMP_TOKEN).replace(repo, REPO_TOKEN)
    return value


def resolved(experiment: str, model: str) -> dict:
    """The resolved config of one entry as plain data, machine paths replaced by tokens."""
    from omegaconf import OmegaConf

    with tempfile.TemporaryDirectory() as tmp:
        cfg = compose_config(overrides(experiment, model), tmp_path=Path(tmp))
        plain = OmegaConf.to_container(cfg, resolve=True)
        return _scrub(plain, str(REPO), str(Path(tmp)))


def path_of(experiment: str, model: str) -> Path:
    return HERE / f"{experiment}__{model}.json"


def main() -> None:
    for experiment in EXPERIMENTS:
        for model in MODELS:
            path_of(experiment, model).write_text(json.dumps(resolved(experiment, model), indent=1, sort_keys=True)
                                                  + "\n")
            print("wrote", path_of(experiment, model).relative_to(REPO))


if __name__ == "__main__":
    main()
