"""The embedded GR-1 tabletop suite's task registry: ids, instructions and layouts (no robosuite import here).

Four tasks in the spirit of App. C's two families (novel-object transfer between a source region and a receptacle;
object placement with container closing), built by :mod:`gala_exp.envs.scene` from robosuite's own classes::

    gala_sim/PnPCanFromPlateToBin          pick the can from the plate and place it in the bin
    gala_sim/PnPCanFromCuttingboardToPan   pick the can from the cutting board and place it in the pan
    gala_sim/PnPCanFromPlacematToBasket    pick the can from the placemat and place it in the basket
    gala_sim/PnPCanToBoxClose              pick the can from the tray, place it in the box and close the lid

Layout (world frame: table centre at the origin, +x away from the robot, +y the robot's left; the robot's pelvis
stands at x = -0.55): the source (plate, board, mat, tray) is sampled on the robot's right, the receptacle on the
centre-left, each centre uniformly in its region with a small random yaw; the object sits on the source with a
small random offset and any yaw. The regions keep the two footprints apart for every draw (tested).
Every task uses robosuite's ``CanObject`` because the scripted expert grasps it reliably (docs/design.md §14: can 10/10,
box 2/5, bread 1/5 with a side grasp).

*Readings* (App. C / RoboCasa give no geometry for an embedded suite): the receptacles are robosuite ``Bin``
composites of different sizes and colours (bin, a low pan, a taller basket), RoboCasa's meshes being unavailable;
the closing task's container is a lidded box (:class:`~gala_exp.envs.scene.LiddedBox`: a ``Bin`` with a
``BoxObject`` lid on a hinge, assembled like robosuite's ``HingedBoxObject``, whose base is a solid block that can
hold nothing), with the hinge on the box's left side so the right hand places and the left hand closes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["RECEPTACLES", "SOURCES", "TASKS", "TaskSpec", "get_task"]


@dataclass(frozen=True)
class TaskSpec:
    """One task: ``id``, the language ``instruction``, what is where, and the placement regions (metres, world).

    ``source_region`` / ``receptacle_region``: ``((x_lo, x_hi), (y_lo, y_hi))`` of the centre's uniform draw.
    ``object_offset``: the half-width of the object's uniform offset from the source's centre (x and y).
    ``close_lid``: success also needs the lid closed (lid hinge angle below ``lid_closed_rad``).
    """

    id: str
    instruction: str
    obj: str = "can"
    source: str = "plate"
    receptacle: str = "bin"
    close_lid: bool = False
    source_region: tuple = ((-0.22, -0.16), (-0.28, -0.20))
    receptacle_region: tuple = ((-0.20, -0.14), (0.01, 0.08))
    object_offset: float = 0.015
    extra: dict = field(default_factory=dict)

    @property
    def short(self) -> str:
        return self.id.split("/")[-1]


#: source kinds (sizes and textures: scene.SOURCE_SIZES)
SOURCES = ("plate", "cutting_board", "placemat", "tray")
#: receptacle kinds (sizes and colours: scene.RECEPTACLE_SIZES)
RECEPTACLES = ("bin", "pan", "basket", "lidded_box")

TASKS: dict[str, TaskSpec] = {}


def _register(spec: TaskSpec) -> None:
    if spec.id in TASKS:
        raise ValueError(f"task {spec.id!r} registered twice")
    if spec.source not in SOURCES or spec.receptacle not in RECEPTACLES:
        raise ValueError(f"{spec.id}: unknown source {spec.source!r} or receptacle {spec.receptacle!r}")
    TASKS[spec.id] = spec


_register(TaskSpec("gala_sim/PnPCanFromPlateToBin", "pick the can from the plate and place it in the bin",
                   source="plate", receptacle="bin"))
_register(TaskSpec("gala_sim/PnPCanFromCuttingboardToPan",
                   "pick the can from the cutting board and place it in the pan",
                   source="cutting_board", receptacle="pan"))
_register(TaskSpec("gala_sim/PnPCanFromPlacematToBasket", "pick the can from the placemat and place it in the basket",
                   source="placemat", receptacle="basket"))
_register(TaskSpec("gala_sim/PnPCanToBoxClose", "pick the can from the tray, place it in the box and close the lid",
                   source="tray", receptacle="lidded_box", close_lid=True,
                   receptacle_region=((-0.18, -0.13), (0.00, 0.06))))


def get_task(task: str) -> TaskSpec:
    """The spec of ``task`` (a full id, or its short name such as ``PnPCanToBoxClose``); a clear error otherwise."""
    if task in TASKS:
        return TASKS[task]
    by_short = {s.short: s for s in TASKS.values()}
    if task in by_short:
        return by_short[task]
    raise KeyError(f"unknown embedded sim task {task!r}; known: {sorted(TASKS)}")
