"""The embedded GR-1 tabletop suite's task registry: ids, instructions and layouts (no robosuite import here).

Six tasks in the spirit of App. C's two families (novel-object transfer between a source region and a receptacle;
object placement with container closing), built by :mod:`gala_exp.envs.scene` from robosuite's own classes::

    gala_sim/PnPCanFromPlateToBin          pick the can from the plate and place it in the bin
    gala_sim/PnPCanFromCuttingboardToPan   pick the can from the cutting board and place it in the pan
    gala_sim/PnPCanFromPlacematToBasket    pick the can from the placemat and place it in the basket
    gala_sim/PnPCanToBoxClose              pick the can from the tray, place it in the box and close the lid
    gala_sim/PnPCanToDrawerClose           pick the can from the cutting board, place it in the drawer and close
                                           the drawer (a slide joint, graded on its position as RoboCasa grades one)
    gala_sim/PnPNovelBottleFromPlateToBin  pick the bottle from the plate and place it in the bin, the can standing
                                           on the table as a distractor (another object class; only the bottle is
                                           graded)

The first four are the ones stage 2 trains and is measured on (``evaluator=sim_mini``); ``evaluator=sim_suite``
runs all six.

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
hold nothing), with the hinge on the box's left side so the right hand places and the left hand closes. The drawer
task's cabinet (:class:`~gala_exp.envs.scene.DrawerCabinet`: four plates and a ``Bin`` drawer with a front panel on
a slide joint) stands centre-left with the drawer pulled out 12 cm towards the robot; closed = within 2 cm of its
stop. The novel object is robosuite's ``BottleObject`` (19 cm tall, the can's radius: the expert's side grasp holds
it, 10/10), the distractor the can, behind the path between source and receptacle.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["RECEPTACLES", "SOURCES", "TASKS", "TaskSpec", "get_task"]


@dataclass(frozen=True)
class TaskSpec:
    """One task: ``id``, the language ``instruction``, what is where, and the placement regions (metres, world).

    ``source_region`` / ``receptacle_region``: ``((x_lo, x_hi), (y_lo, y_hi))`` of the centre's uniform draw.
    ``object_offset``: the half-width of the object's uniform offset from the source's centre (x and y).
    ``close_lid``: success also needs the lid closed (lid hinge angle below ``scene.LID_CLOSED_RAD``).
    ``close_drawer``: success also needs the drawer pushed in (its slide below ``scene.DRAWER_CLOSED_M``).
    ``distractor``: another object stands on the table (in ``distractor_region``); only ``obj`` is graded.
    """

    id: str
    instruction: str
    obj: str = "can"
    source: str = "plate"
    receptacle: str = "bin"
    close_lid: bool = False
    close_drawer: bool = False
    distractor: str | None = None
    distractor_region: tuple = ((0.04, 0.10), (-0.14, -0.06))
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
RECEPTACLES = ("bin", "pan", "basket", "lidded_box", "drawer")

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
_register(TaskSpec("gala_sim/PnPCanToDrawerClose",
                   "pick the can from the cutting board, place it in the drawer and close the drawer",
                   source="cutting_board", receptacle="drawer", close_drawer=True,
                   receptacle_region=((-0.03, 0.01), (0.02, 0.07))))
_register(TaskSpec("gala_sim/PnPNovelBottleFromPlateToBin", "pick the bottle from the plate and place it in the bin",
                   obj="bottle", source="plate", receptacle="bin", distractor="can"))


def get_task(task: str) -> TaskSpec:
    """The spec of ``task`` (a full id, or its short name such as ``PnPCanToBoxClose``); a clear error otherwise."""
    if task in TASKS:
        return TASKS[task]
    by_short = {s.short: s for s in TASKS.values()}
    if task in by_short:
        return by_short[task]
    raise KeyError(f"unknown embedded sim task {task!r}; known: {sorted(TASKS)}")
