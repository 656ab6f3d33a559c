"""The method registry: one entry per stage-1 method (the rows of App. B's table and App. C's comparison), the
shape of timm's ``register_model`` + default cfgs (docs/design.md §8).

::

    name                conf/model/<name>.yaml, probe.method, model/tokenizer=<name>, the zoo arch (<name>.<tag>)
      display           the table label (GALA, GALA w/o PC, OPFA, METIS, Native Kinematics)
      geometry          the geometry variant: conf/model/geometry/<geometry>.yaml, the built variant's ``.name``
      streams           how its geometric latent is laid out -> the probe's input streams and the bridge's targets:
                          "shared"     one bimanual latent (Q tokens), fed to both hand slots of the probe
                          "per_hand"   one latent per hand (Q tokens each)
                          "per_frame"  per-frame, per-hand point-cloud codes (OPFA): the probe reads all four
                                       1024-d embeddings, the bridge the goal frame's codes per hand
                          "none"       no geometric latent
      visual_partner    the method whose visual latent it is paired with (OPFA has none of its own: GALA w/o PC's)
      zoo_tag           the tag of its published entries (``<name>.<zoo_tag>``)

Every list of methods reads this registry: the probe (:data:`gala_exp.models.probe.module.METHODS`), the probe
protocol's geometry check, the tables' labels and order, the bridge, and the YAML sweeps through the resolver
``${gala:methods}`` (:func:`sweep_value`: ``gala,gala_wo_pc,opfa,metis,native_kinematics``). Adding a method is
one :func:`register` call plus its conf deltas (``conf/model/<name>.yaml``, ``conf/model/tokenizer/<name>.yaml``
and its slot in ``conf/probe/app_b.yaml``'s ``checkpoints``). Standard library only (omegaconf when a config
resolves ``${gala:methods}``).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

__all__ = ["STREAM_LAYOUTS", "Method", "by_geometry", "get", "names", "register", "sweep_value", "unregister",
           "zoo_checkpoints"]

STREAM_LAYOUTS = ("shared", "per_hand", "per_frame", "none")


@dataclass(frozen=True)
class Method:
    """One registry entry (module docstring)."""

    name: str
    display: str
    geometry: str
    streams: str
    visual_partner: str | None = None
    zoo_tag: str = "mini"

    def __post_init__(self) -> None:
        if self.streams not in STREAM_LAYOUTS:
            raise ValueError(f"method {self.name!r}: streams must be one of {STREAM_LAYOUTS}, got {self.streams!r}")

    @property
    def has_visual(self) -> bool:
        """Whether it has a visual latent of its own (else :attr:`visual_partner` supplies one)."""
        return self.visual_partner is None

    @property
    def zoo_entry(self) -> str:
        return f"{self.name}.{self.zoo_tag}"


_REGISTRY: dict[str, Method] = {}


def register(method: Method, *, overwrite: bool = False) -> Method:
    """Add ``method`` (registration order = table order). A second entry of a name is an error unless
    ``overwrite`` (then a warning, as timm warns on a duplicate model name); the name keeps its position."""
    if method.name in _REGISTRY:
        if not overwrite:
            raise ValueError(f"method {method.name!r} is already registered (overwrite=True replaces it)")
        warnings.warn(f"replacing the registered method {method.name!r}", stacklevel=2)
    if method.visual_partner is not None and method.visual_partner not in _REGISTRY:
        raise ValueError(f"method {method.name!r}: its visual partner {method.visual_partner!r} is not registered")
    _REGISTRY[method.name] = method
    return method


def unregister(name: str) -> Method:
    """Remove a method (a test's made-up one, for instance); returns it."""
    if name not in _REGISTRY:
        raise KeyError(f"no method {name!r}; registered: {names()}")
    return _REGISTRY.pop(name)


def get(name: str) -> Method:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; registered: {names()}") from None


def names() -> tuple[str, ...]:
    """Registered method names in table order."""
    return tuple(_REGISTRY)


def by_geometry(geometry: str) -> Method:
    """The first method built on the geometry variant ``geometry``."""
    for m in _REGISTRY.values():
        if m.geometry == geometry:
            return m
    raise KeyError(f"no registered method has geometry {geometry!r}; registered: "
                   f"{ {m.name: m.geometry for m in _REGISTRY.values()} }")


def sweep_value(tag: str | None = None) -> str:
    """``${gala:methods}``: the registered names as one Hydra sweep value (``a,b,c``); ``${gala:methods,<tag>}``:
    their ``model/tokenizer`` choices of the entries ``<name>.<tag>`` (``conf/model/tokenizer/<name>_<tag>.yaml``:
    ``gala_sim,gala_wo_pc_sim,...``)."""
    if tag is None:
        return ",".join(names())
    if not isinstance(tag, str) or not tag.isidentifier():
        raise ValueError(f"${{gala:methods,<tag>}}: the tag must be a zoo tag such as 'sim', got {tag!r}")
    return ",".join(f"{n}_{tag}" for n in names())


def zoo_checkpoints() -> dict[str, str]:
    """``${gala:zoo_checkpoints}``: ``{method: "zoo:<name>.<zoo_tag>"}`` for every registered method (the probe
    table from the published entries)."""
    return {m.name: f"zoo:{m.zoo_entry}" for m in _REGISTRY.values()}


# The paper's five, in its table order (Table IV / App. B).
register(Method("gala", "GALA", geometry="points_shared", streams="shared"))
register(Method("gala_wo_pc", "GALA w/o PC", geometry="none", streams="none"))
register(Method("opfa", "OPFA", geometry="opfa", streams="per_frame", visual_partner="gala_wo_pc"))
register(Method("metis", "METIS", geometry="hand_motion", streams="per_hand"))
register(Method("native_kinematics", "Native Kinematics", geometry="native", streams="per_hand"))


def _install_resolver_key() -> None:
    from gala_exp import resolvers

    resolvers.add("methods", sweep_value)
    resolvers.add("zoo_checkpoints", zoo_checkpoints)
    resolvers.register_resolver()


_install_resolver_key()
