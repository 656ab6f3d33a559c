"""The config layer: structured-config schemas for conf/ (`schemas`) and the command-line keys that moved
(`legacy`). Importing this package registers the schemas in Hydra's ConfigStore, which conf/'s defaults lists name:
whatever composes conf/config.yaml (run.py, the tests' compose_config, bench/stage1.py) imports it first."""

from gala_exp.config.legacy import MovedOverrideError, check_overrides, exit_on_moved_overrides
from gala_exp.config.schemas import register_schemas

register_schemas()

__all__ = ["MovedOverrideError", "check_overrides", "exit_on_moved_overrides", "register_schemas"]
