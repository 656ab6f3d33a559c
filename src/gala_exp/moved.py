"""Where moved modules went: one table of old -> new module paths, read by three things.

- ``import gala_exp.<old>`` (an old ``_target_`` in a config, a pickle, a user's script) imports the module at its
  new path under the old name, with a ``FutureWarning`` naming the new one (:class:`MovedModuleFinder`, installed
  by ``import gala_exp``);
- ``python -m gala_exp.<old>`` prints where the module went and exits with status 1, so an old command line fails
  with the new one in front of the user, never by running something else;
- a zoo card whose ``_target_`` names an old path is rewritten to the new path when it is built, with a warning
  (:func:`new_target`; ``gala_exp.zoo.store``), so a rename never needs a republish.

Standard library only.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings

__all__ = ["MOVED_MODULES", "MovedModuleFinder", "install", "new_module", "new_target"]

#: old module path -> new module path (a prefix: submodules follow their package).
MOVED_MODULES: dict[str, str] = {
    "gala_exp.data.lerobot": "gala_exp.lerobot",
    "gala_exp.data.hands": "gala_exp.lerobot.hands",
    "gala_exp.data.mini.procedural_hand": "gala_exp.embodiments.procedural_hand",
    "gala_exp.data.mini": "gala_exp.synth.mini",
    "gala_exp.data.stage2": "gala_exp.processors.stage2",
    "gala_exp.eval.sources": "gala_exp.sources",
    "gala_exp.eval.sim.tasks": "gala_exp.envs.tasks",
    "gala_exp.eval.sim.scene": "gala_exp.envs.scene",
    "gala_exp.eval.sim.envs": "gala_exp.envs.gr1_tabletop",
    "gala_exp.eval.sim.adapter": "gala_exp.envs.adapter",
    "gala_exp.eval.sim.experts": "gala_exp.envs.experts",
    "gala_exp.eval.sim.policies": "gala_exp.policies.base",
    "gala_exp.eval.sim.server": "gala_exp.policies.server",
    "gala_exp.eval.sim.vla_policy": "gala_exp.policies.vla",
    "gala_exp.eval.sim.demos": "gala_exp.synth.sim_demos",
    "gala_exp.eval.sim.protocol": "gala_exp.eval.rollout",
    "gala_exp.eval.sim.evaluator": "gala_exp.eval.simulation",
    "gala_exp.eval.sim.robocasa_client": "gala_exp.eval.robocasa",
}
#: old packages whose modules went to several places: importable (empty) so their moved children resolve.
MOVED_PACKAGES = ("gala_exp.eval.sim",)


def new_module(name: str) -> str | None:
    """The new path of module ``name`` (longest old prefix wins), or None when it did not move."""
    parts = name.split(".")
    for n in range(len(parts), 0, -1):
        head = ".".join(parts[:n])
        if head in MOVED_MODULES:
            return ".".join([MOVED_MODULES[head], *parts[n:]])
    return None


def new_target(target: str) -> str | None:
    """The new dotted path of a ``_target_`` (``module.attr``) whose module moved, or None."""
    parts = target.split(".")
    for n in range(len(parts), 0, -1):
        moved = new_module(".".join(parts[:n]))
        if moved is not None:
            return ".".join([moved, *parts[n:]])
    return None


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, old: str, new: str | None) -> None:
        self.old, self.new = old, new

    def create_module(self, spec):
        if self.new is None:  # a dissolved package: an empty one, so its moved children import
            module = types.ModuleType(self.old, f"{self.old} moved: its modules are {self._children()}")
            module.__path__ = []
            return module
        warnings.warn(f"{self.old} moved to {self.new}; import it from there", FutureWarning, stacklevel=3)
        return importlib.import_module(self.new)

    def exec_module(self, module) -> None:
        pass

    def _children(self) -> str:
        return ", ".join(f"{o.rsplit('.', 1)[1]} -> {n}" for o, n in MOVED_MODULES.items() if o.startswith(self.old + "."))

    def get_code(self, fullname):  # `python -m <old>`: say where it went, run nothing
        where = (f"python -m {self.new}" if self.new else self._children())
        return compile(f"import sys\nsys.exit({f'{self.old} moved: {where}'!r})", f"<moved {self.old}>", "exec")

    def is_package(self, fullname) -> bool:
        return False


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of moved modules (module docstring)."""

    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith("gala_exp."):
            return None
        if fullname.endswith(".__main__") and fullname.rsplit(".", 1)[0] in MOVED_PACKAGES:  # python -m <package>
            return importlib.machinery.ModuleSpec(fullname, _AliasLoader(fullname.rsplit(".", 1)[0], None))
        if fullname in MOVED_PACKAGES:
            return importlib.machinery.ModuleSpec(fullname, _AliasLoader(fullname, None), is_package=True)
        new = new_module(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(fullname, new))


def install() -> None:
    """Put :class:`MovedModuleFinder` first on ``sys.meta_path`` (once): an old name must never be found as a file
    of a package it was aliased to (that would load a second copy of the module)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())
