"""The config layer: structured-config schemas for conf/ (`schemas`) and the command-line keys that moved (`legacy`).
Importing this package readies everything conf/ names: the schemas in Hydra's ConfigStore (the defaults lists name
them) and the `${gala:...}` resolver keys of the embodiment and method registries and the trainer's precision
(gala_exp.resolvers). Whatever composes conf/config.yaml (run.py, the tests' compose_config, bench/stage1.py) imports
it first."""

import gala_exp.embodiments  # noqa: F401  (registers ${gala:embodiments}, ${gala:gr1_released_order}, ...)
import gala_exp.models.methods  # noqa: F401  (registers ${gala:methods})
import gala_exp.trainer  # noqa: F401  (registers ${gala:cpu_precision})
from gala_exp.config.legacy import MovedOverrideError, check_overrides, exit_on_moved_overrides
from gala_exp.config.schemas import register_schemas

register_schemas()

__all__ = ["MovedOverrideError", "check_overrides", "exit_on_moved_overrides", "register_schemas"]
