"""The robosuite side of the embedded GR-1 tabletop suite: one ``ManipulationEnv`` subclass for every task.

:class:`TabletopScene` builds, from a :class:`~gala_exp.envs.tasks.TaskSpec`, robosuite's ``TableArena``, the
``GR1FixedLowerBody`` robot with its Fourier hands under the BASIC composite controller (arms, torso and head as
absolute ``JOINT_POSITION`` parts: :func:`controller_config`), a source slab (plate / cutting board / placemat /
tray: robosuite ``CylinderObject`` / ``BoxObject``), a receptacle (robosuite ``Bin`` composites, or the
:class:`LiddedBox`) and robosuite's ``CanObject``, placed per reset by a ``SequentialCompositeSampler`` of
``UniformRandomSampler``s drawing from ``self.rng`` (so seeding that generator seeds the layout). The source and
receptacle regions are disjoint by construction (their rotated footprints never meet: tested), so the samplers'
own overlap test — circumscribed circles, which rejects most layouts of a long tray beside a box — is off for the
receptacle.

Success (:meth:`TabletopScene.success_terms`, the environment's own check) = the object's centre lies inside the
receptacle's inner walls (in the receptacle's own frame, which may have been pushed), between its floor and its rim
plus half the object's height, the object touches the receptacle, no geom of either hand touches the object, and,
for a closing task, the lid's hinge angle is below ``LID_CLOSED_RAD``.

*Readings* (RoboCasa's scenes are not available here): table top at ``TABLE_TOP_Z`` = 0.85 m (a kitchen counter;
at robosuite's 0.8 m the expert needs > 0.6 rad of waist pitch), 0.8 x 1.2 m, robot at robosuite's own table offset
(pelvis at x = -0.55); the receptacles are robosuite ``Bin`` composites with opaque walls.
"""

from __future__ import annotations

import copy
import hashlib
import logging
import os
from pathlib import Path

import mujoco
import numpy as np

from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.objects import (Bin, BottleObject, BoxObject, CanObject, CompositeBodyObject, CompositeObject,
                                      CylinderObject)
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import CustomMaterial, array_to_string
from robosuite.utils.placement_samplers import SequentialCompositeSampler, UniformRandomSampler

from gala_exp.envs.tasks import TaskSpec


class _KnownRobosuiteNotes(logging.Filter):
    """Drop robosuite's per-build notes that say nothing here: GR1FixedLowerBody has no base and no legs (so the
    BASIC composite config's parts for them are skipped, by design), and the controller file it loaded. Every other
    robosuite message passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.getMessage()
        return not ("but the robot does not have this component" in msg
                    or msg.startswith("Loading controller configuration from"))


logging.getLogger("robosuite_logs").addFilter(_KnownRobosuiteNotes())

__all__ = ["DRAWER_CLOSED_M", "DRAWER_OPEN_M", "LID_CLOSED_RAD", "LID_OPEN_RAD", "LIFT_M", "TIPPED_RAD", "ROBOT", "TABLE_TOP_Z",
           "VISUAL_MAX_FACES", "DrawerCabinet", "LiddedBox", "TabletopScene", "controller_config", "decimated_mesh",
           "mesh_cache_dir"]

ROBOT = "GR1FixedLowerBody"
TABLE_TOP_Z = 0.85
TABLE_SIZE = (0.8, 1.2, 0.05)
LID_OPEN_RAD = 1.9  # the lid rests on its joint limit, ~19 degrees past vertical, leaning outwards
LID_CLOSED_RAD = 0.15  # ~9 degrees: "closed" (the lid lies on the walls at 0)
LIFT_M = 0.03  # "lifted": the object's centre 3 cm above where it came to rest (a failure-mode reading, not success)
TIPPED_RAD = float(np.pi / 4)  # "tipped": the can's axis > 45 degrees from upright, not within the receptacle's walls
DRAWER_OPEN_M = 0.12  # *reading*: the drawer starts pulled out this far (metres along its slide)
DRAWER_CLOSED_M = 0.02  # *reading*: "closed" = pushed in to within 2 cm of its stop (RoboCasa grades a drawer's
                        # joint the same way: its position against the joint's range)
#: source kind -> (half sizes x, y, z in metres — the plate: radius, radius, half height — , robosuite texture)
SOURCE_SIZES = {"plate": ((0.085, 0.085, 0.006), "Ceramic"), "cutting_board": ((0.11, 0.08, 0.009), "WoodLight"),
                "placemat": ((0.12, 0.09, 0.002), "FeltGray"), "tray": ((0.10, 0.085, 0.006), "SteelBrushed")}
SOURCE_ROTATION = (-0.15, 0.15)  # rad about z, uniform
RECEPTACLE_ROTATION = (-0.12, 0.12)
#: object kind -> robosuite class (the object to move, and a task's distractor)
OBJECTS = {"can": CanObject, "bottle": BottleObject}
#: receptacle kind -> (outer size x, y, z in metres, wall thickness, rgba)
RECEPTACLE_SIZES = {
    "bin": ((0.17, 0.17, 0.07), 0.008, (0.35, 0.22, 0.12, 1.0)),
    "pan": ((0.19, 0.19, 0.035), 0.006, (0.18, 0.18, 0.2, 1.0)),
    "basket": ((0.16, 0.19, 0.09), 0.008, (0.72, 0.55, 0.32, 1.0)),
    "lidded_box": ((0.15, 0.15, 0.10), 0.008, (0.2, 0.35, 0.6, 1.0)),
    "drawer": ((0.17, 0.16, 0.065), 0.008, (0.55, 0.42, 0.3, 1.0)),  # the drawer itself; its cabinet: DrawerCabinet
}


#: *reading*: the robot's and hands' visual meshes (group 1; no collision geom uses them) are decimated to at most
#: this many faces each before the model compiles. The shipped meshes carry 503k visual faces (the waist-roll link
#: alone 174k) that a software rasteriser draws for a 128-px ego frame; at 1,000 faces per mesh (63k in all) the
#: frame renders 3.5x faster and its pixels move by 1.2/255 on average (bench/sim.py). Physics is untouched:
#: masses, inertias and collision geoms are the model's own (tested). None keeps the shipped meshes.
VISUAL_MAX_FACES = 1000

#: RoboCasa GR-1 tabletop's ego camera, as its source sets it (robocasa-gr1-tabletop-tasks,
#: ``environments/tabletop/tabletop.py`` ``set_cameras``: camera ``egoview`` on the head-pitch body, 77 degrees of
#: vertical field of view) and renders it (``models/robots`` key converters: 1280 x 800). The datasets' ego view
#: (``video.ego_view_bg_crop_pad_res256_freq20``, ``utils/gym_utils/gymnasium_groot.py`` ``process_img_cotrain``)
#: is its crop ``ROBOCASA_EGO_CROP`` (rows, then columns) resized to 720 x 480, padded to 720 x 720 and resized to 256.
ROBOCASA_EGO = {"body": "robot0_head_pitch", "pos": (0.22982822, 0.0, 0.0905), "quat": (0.676, 0.205, -0.205, -0.676),
                "fovy": 77.0, "size": (1280, 800)}
ROBOCASA_EGO_CROP = (310, 770, 110, 1130)
ROBOCASA_CAMERA, ROBOCASA_CROP_CAMERA = "egoview", "egoview_crop"


def robocasa_crop_intrinsics(width: int, height: int) -> dict[str, str]:
    """MuJoCo camera attributes that render RoboCasa's ego-view crop directly at ``width`` x ``height`` pixels: the
    1280 x 800 camera's pinhole (focal length 400 / tan(38.5 deg) px, principal point at the image centre) mapped by
    the crop and its (anisotropic) resize, so no 1280 x 800 frame is rendered. MuJoCo's principal-point attribute
    is the image centre minus the principal point, in pixels."""
    (W0, H0), (r0, r1, c0, c1) = ROBOCASA_EGO["size"], ROBOCASA_EGO_CROP
    if width < 1 or height < 1:
        raise ValueError(f"the crop camera needs a positive size, got {width} x {height}")
    f = (H0 / 2) / np.tan(np.radians(ROBOCASA_EGO["fovy"] / 2))
    sx, sy = width / (c1 - c0), height / (r1 - r0)
    u0, v0 = (W0 / 2 - c0) * sx, (H0 / 2 - r0) * sy  # the principal point in the output's pixels, from top-left
    return {"resolution": f"{width} {height}", "sensorsize": f"{width} {height}",
            "focalpixel": f"{f * sx!r} {f * sy!r}", "principalpixel": f"{width / 2 - u0!r} {height / 2 - v0!r}"}


#: bumped whenever the decimation changes, so no cached mesh of an earlier version is served
DECIMATION_VERSION = "v2"


def mesh_cache_dir() -> Path:
    """Where decimated meshes are kept: ``$GALA_MESH_CACHE``, else ``$XDG_CACHE_HOME/gala_exp/meshes``."""
    env = os.environ.get("GALA_MESH_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "gala_exp" / "meshes"


def decimated_mesh(path: str | os.PathLike, max_faces: int, cache: Path | None = None) -> Path:
    """A copy of the mesh file at ``path`` with at most ``max_faces`` faces (quadric decimation, fast-simplification),
    kept in :func:`mesh_cache_dir` under a name keyed by the source's sha256 and ``max_faces``; a mesh already within
    the budget is returned as it is. Written atomically, so concurrent workers can share the cache."""
    import trimesh

    src = Path(path)
    if max_faces < 4:
        raise ValueError(f"max_faces must be >= 4, got {max_faces}")
    key = hashlib.sha256(src.read_bytes()).hexdigest()[:16]
    out = (cache or mesh_cache_dir()) / f"{src.stem}-{key}-f{max_faces}-{DECIMATION_VERSION}.stl"
    if out.exists():
        return out
    # STL stores three vertices per face: merge the shared ones first, or every face is its own island and the
    # decimation shreds the surface (the robot then renders as scattered specks)
    mesh = trimesh.load(src, force="mesh", process=True)
    if len(mesh.faces) <= max_faces:
        return src
    import fast_simplification

    points, faces = fast_simplification.simplify(np.asarray(mesh.vertices, np.float32),
                                                 np.asarray(mesh.faces, np.int64),
                                                 target_reduction=1.0 - max_faces / len(mesh.faces))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + f".tmp-{os.getpid()}")
    trimesh.Trimesh(points, faces, process=False).export(tmp, file_type="stl")
    os.replace(tmp, out)
    return out


def _decimate_visual_meshes(models, max_faces: int) -> int:
    """Point every mesh asset of ``models`` that only visual geoms (group 1) use at a decimated copy; returns how
    many were replaced. A mesh any other geom uses (a collision geom) is left alone."""
    users: dict[str, set[str]] = {}
    for mdl in models:
        for g in mdl.worldbody.iter("geom"):
            if g.get("mesh"):
                users.setdefault(g.get("mesh"), set()).add(g.get("group", "0"))
    n = 0
    for mdl in models:
        for e in mdl.asset.findall("mesh"):
            if users.get(e.get("name")) == {"1"} and e.get("file"):
                new = decimated_mesh(e.get("file"), max_faces)
                if str(new) != e.get("file"):
                    e.set("file", str(new))
                    n += 1
    return n


def controller_config(kp: float = 1000.0) -> dict:
    """robosuite's BASIC composite config for GR1FixedLowerBody with arms, torso and head as absolute
    ``JOINT_POSITION`` parts (fixed impedance ``kp``, critically damped); the hands keep BASIC's GRIP controllers.
    Action layout (32): right arm 0:7, left arm 7:14, torso 14:17, head 17:20, right hand 20:26, left hand 26:32."""
    cfg = copy.deepcopy(load_composite_controller_config(controller="BASIC", robot=ROBOT))
    for part in ("right", "left", "torso", "head"):
        old = cfg["body_parts"][part]
        new = {"type": "JOINT_POSITION", "input_type": "absolute", "impedance_mode": "fixed", "kp": kp,
               "damping_ratio": 1.0, "input_max": 1, "input_min": -1, "output_max": 1, "output_min": -1,
               "interpolation": None}
        if "gripper" in old:
            new["gripper"] = old["gripper"]
        cfg["body_parts"][part] = new
    return cfg


def _material(name: str, texture: str, repeat: str = "1 1") -> CustomMaterial:
    return CustomMaterial(texture=texture, tex_name=f"{name}_tex", mat_name=f"{name}_mat",
                          tex_attrib={"type": "cube"}, mat_attrib={"texrepeat": repeat, "specular": "0.2",
                                                                  "shininess": "0.1"})


class LiddedBox(CompositeBodyObject):
    """An open box (robosuite ``Bin``) with a ``BoxObject`` lid on a hinge along the box's +y top edge.

    The hinge angle is 0 with the lid lying on the walls and grows as the lid's free (-y) edge lifts; its range is
    [0, ``open_limit``], and past 90 degrees gravity holds the lid open against the limit, so closing it means
    pushing it back over the vertical (then it falls shut). Assembled as robosuite's ``HingedBoxObject`` is
    (``CompositeBodyObject`` with ``body_joints``), whose base is a solid block.
    """

    def __init__(self, name: str, size=(0.15, 0.15, 0.10), wall: float = 0.008, lid_thickness: float = 0.01,
                 rgba=(0.2, 0.35, 0.6, 1.0), open_limit: float = LID_OPEN_RAD + 0.05, density: float = 600.0):
        self.size, self.wall, self.lid_thickness = np.asarray(size, float), float(wall), float(lid_thickness)
        base = Bin(name="base", bin_size=self.size, wall_thickness=wall, transparent_walls=False, use_texture=False,
                   rgba=rgba, density=density)
        lid = BoxObject(name="lid", size=(self.size[0] / 2, self.size[1] / 2, lid_thickness / 2),
                        rgba=(0.85, 0.65, 0.3, 1.0), density=300.0)
        hinge = {"name": "lid_hinge", "type": "hinge", "axis": "-1 0 0",
                 "pos": array_to_string([0.0, self.size[1] / 2, -lid_thickness / 2]), "limited": "true",
                 "range": f"0 {open_limit}", "damping": "0.02", "armature": "0.0005"}
        super().__init__(name=name, objects=[base, lid],
                         object_locations=[np.zeros(3), np.array([0.0, 0.0, self.size[2] / 2 + lid_thickness / 2])],
                         object_quats=[None, None], object_parents=[None, base.root_body],
                         body_joints={lid.root_body: [hinge]})
        self.lid_joint = self.naming_prefix + "lid_hinge"


class DrawerCabinet(CompositeBodyObject):
    """A cabinet on the table with one drawer (a robosuite ``Bin``) on a slide joint, opening towards -x (the robot).

    The housing is one body of four plates (top, back, both sides; open at the front and below — the drawer hangs on
    its joint); the drawer carries a front panel wider than the opening. The slide coordinate is how far the drawer
    is pulled out (metres, 0 = pushed in against the stop, range [0, ``open_limit``]), so closing it means pushing the
    front panel away from the robot. ``size`` is the drawer's outer (depth, width, height); the housing leaves
    ``clearance`` around it and ``headroom`` above the drawer's rim for what stands in it (the can: 8.1 cm).
    """

    def __init__(self, name: str, size=(0.17, 0.16, 0.065), wall: float = 0.008, rgba=(0.55, 0.42, 0.3, 1.0),
                 plate: float = 0.012, clearance: float = 0.004, headroom: float = 0.045, open_limit: float = 0.15,
                 density: float = 2500.0):
        self.size, self.wall = np.asarray(size, float), float(wall)
        dx, dy, dz = self.size
        inner = np.array([dx + clearance, dy + 2 * clearance, dz + clearance + headroom])  # the opening's box
        self.housing_size = inner + np.array([plate, 2 * plate, plate])  # outer (no plate in front or below)
        hx, hy, hz = self.housing_size / 2
        boxes = [  # (half size, centre) in the housing's frame (its bounding box's centre)
            ((hx, hy, plate / 2), (0.0, 0.0, hz - plate / 2)),                               # top
            ((plate / 2, hy, hz - plate / 2), (hx - plate / 2, 0.0, -plate / 2)),            # back
            ((hx - plate / 2, plate / 2, hz - plate / 2), (-plate / 2, hy - plate / 2, -plate / 2)),   # left
            ((hx - plate / 2, plate / 2, hz - plate / 2), (-plate / 2, -hy + plate / 2, -plate / 2)),  # right
        ]
        housing = CompositeObject("housing", total_size=self.housing_size / 2, geom_types=["box"] * 4,
                                  geom_sizes=[np.array(b[0]) for b in boxes],
                                  geom_locations=[np.array(b[1]) for b in boxes],
                                  geom_names=["top", "back", "left", "right"],
                                  geom_rgbas=[(0.82, 0.8, 0.76, 1.0)] * 4, density=density,
                                  locations_relative_to_center=True, joints=None)
        drawer = Bin(name="drawer", bin_size=self.size, wall_thickness=wall, transparent_walls=False,
                     use_texture=False, rgba=rgba, density=600.0)
        self.panel = np.array([0.006, dy / 2 + clearance + plate / 2, dz / 2 + 0.012])  # half sizes
        front = BoxObject(name="front", size=self.panel, rgba=(0.35, 0.25, 0.18, 1.0), density=600.0)
        # the closed drawer: its front wall flush with the housing's front edge, its floor `clearance` above the
        # table (the housing's bottom edge); the panel just in front of the edge (the stop is the joint's limit)
        self.drawer_closed = np.array([-hx + dx / 2, 0.0, -hz + clearance + dz / 2])
        #: in the drawer's frame: the panel's centre, and the centre of its front face (what a hand pushes)
        self.panel_centre = np.array([-dx / 2 - 0.001 - self.panel[0], 0.0, 0.004])
        self.panel_front = self.panel_centre - np.array([self.panel[0], 0.0, 0.0])
        slide = {"name": "drawer_slide", "type": "slide", "axis": "-1 0 0", "pos": "0 0 0", "limited": "true",
                 "range": f"0 {open_limit}", "damping": "5", "armature": "0.01", "frictionloss": "0.05"}
        super().__init__(name=name, objects=[housing, drawer, front],
                         object_locations=[np.zeros(3), self.drawer_closed, self.panel_centre],
                         object_quats=[None, None, None], object_parents=[None, None, drawer.root_body],
                         body_joints={drawer.root_body: [slide]})
        self.drawer_joint = self.naming_prefix + "drawer_slide"
        self.drawer_body = self.naming_prefix + drawer.root_body

    @property
    def bottom_offset(self):
        return np.array([0.0, 0.0, -self.housing_size[2] / 2])

    @property
    def top_offset(self):
        return np.array([0.0, 0.0, self.housing_size[2] / 2])

    @property
    def horizontal_radius(self):
        return float(np.linalg.norm(self.housing_size[:2] / 2))


class TabletopScene(ManipulationEnv):
    """A GR-1 tabletop pick-and-place (and close) task from a TaskSpec; see the module docstring.

    Built with ``hard_reset=False`` (a reset re-places objects in the same compiled model: ~10x faster than a
    rebuild, and set/get of the flattened MuJoCo state stays meaningful across resets) and ``ignore_done`` (the
    gymnasium wrapper owns the step limit).
    """

    def __init__(self, spec: TaskSpec, *, render: bool = False, control_freq: int = 20, seed: int | None = None,
                 kp: float = 1000.0, visual_max_faces: int | None = VISUAL_MAX_FACES,
                 robocasa_crop: tuple[int, int] | None = None, fast_control: bool = True):
        """``robocasa_crop``: (width, height) of the ego content band to render as RoboCasa's cameras do — adds
        RoboCasa's ``egoview`` camera (:data:`ROBOCASA_EGO`) and ``egoview_crop`` (its dataset crop rendered
        directly at that size, :func:`robocasa_crop_intrinsics`) to the head-pitch body. ``fast_control``: the
        control step of :meth:`step` (the same torques, bit for bit, at a fraction of robosuite's Python cost);
        False runs robosuite's own ``step``."""
        self.spec = spec
        self.fast_control = bool(fast_control)
        self.visual_max_faces = visual_max_faces
        self.robocasa_crop = None if robocasa_crop is None else (int(robocasa_crop[0]), int(robocasa_crop[1]))
        self.table_offset = np.array((0.0, 0.0, TABLE_TOP_Z))
        super().__init__(robots=ROBOT, controller_configs=controller_config(kp), initialization_noise=None,
                         use_camera_obs=False, has_renderer=False, has_offscreen_renderer=render,
                         render_camera=None, control_freq=control_freq, horizon=10**9, ignore_done=True,
                         hard_reset=False, renderer="mujoco", seed=seed)

    # ---------------------------------------------------------------------------------------------- control
    def step(self, action):
        """One control step. With ``fast_control``, robosuite's own substep loop (lite physics: ``step1``,
        the controllers, ``step2``, 25 times at 20 Hz) with the same arithmetic at a fraction of its Python cost:
        the first substep runs robosuite's controllers as they are (the goals, the hands' commands, the torques);
        each later one recomputes only the joint-position parts' torques, ``M[q, q] @ (kp * (goal - q) - kd * qd)
        + qfrc_bias[q]`` over the actuators' gears, clipped to their range (as ``LeggedRobot.control``), from the controllers' own goals and gains with one mass
        matrix for all parts (robosuite builds one per part, besides each arm's Jacobians, which a joint-position
        controller does not read); the controllers are looked up again after every reset, which rebuilds them. The hands' commands do not depend on the state within a step, so their
        actuators keep the first substep's. Disabled observables (the env reads MuJoCo directly) are not
        iterated and no observation dict is built (returns None for it). Tested against robosuite's ``step``: the
        same states, bit for bit, over whole episodes (tests/sim/test_fast_control.py)."""
        if not self.fast_control:
            return super().step(action)
        if self.done:
            raise ValueError("executing action in terminated episode")
        if not self.lite_physics:
            raise RuntimeError("fast_control implements robosuite's lite-physics step only")
        self.timestep += 1
        parts = self._joint_position_parts()
        observing = any(o.is_enabled() for o in self._observables.values())
        data, model = self.sim.data, self.sim.model
        full = np.ndarray(shape=(model.nv, model.nv), dtype=np.float64, order="C")
        for i in range(int(self.control_timestep / self.model_timestep)):
            self.sim.step1()
            if i == 0:
                self._pre_action(action, True)  # robosuite's controllers, as they are
            else:
                mujoco.mj_fullM(model._model, full, data.qM)
                bias, qpos, qvel, ctrl = data.qfrc_bias, data.qpos, data.qvel, data.ctrl
                for c, act, gear, low, high in parts:
                    position_error = c.goal_qpos - np.array(qpos[c.qpos_index])
                    vel_pos_error = -np.array(qvel[c.qvel_index])
                    desired = np.multiply(np.array(position_error), np.array(c.kp)) + np.multiply(vel_pos_error, c.kd)
                    torques = np.dot(full[c.qvel_index, :][:, c.qvel_index], desired) + bias[c.qvel_index]
                    ctrl[act] = np.clip(torques / gear, low, high)
            self.sim.step2()
            if observing:
                self._update_observables()
        self.cur_time += self.control_timestep
        reward, done, info = self._post_action(action)
        return None, reward, done, info

    def _joint_position_parts(self) -> list:
        """(controller, actuator ids, gears, ctrl low, ctrl high) of each joint-position part (arms, torso, head):
        what ``LeggedRobot.control`` divides by and clips to; checked once: absolute input, no interpolator, torque compensation on."""
        parts = getattr(self, "_jp_parts", None)
        if parts is not None:
            return parts
        from robosuite.controllers.parts.generic.joint_pos import JointPositionController

        from robosuite.robots.legged_robot import LeggedRobot

        robot = self.robots[0]
        if not isinstance(robot, LeggedRobot):
            raise RuntimeError(f"fast_control follows LeggedRobot.control; the robot is a {type(robot).__name__}")
        parts = []
        for name, c in robot.composite_controller.part_controllers.items():
            if not isinstance(c, JointPositionController):
                continue
            if c.input_type != "absolute" or c.interpolator is not None or not c.use_torque_compensation \
                    or c.impedance_mode != "fixed":
                raise RuntimeError(f"fast_control: the {name} controller is not an absolute, fixed-impedance, "
                                   "uninterpolated joint-position controller with torque compensation")
            act = robot._ref_actuators_indexes_dict[name]
            rng = self.sim.model.actuator_ctrlrange
            parts.append((c, act, self.sim.model.actuator_gear[act, 0], rng[act, 0], rng[act, 1]))
        self._jp_parts = parts
        return parts

    # ---------------------------------------------------------------------------------------------- model
    def _make_source(self):
        kind, n = self.spec.source, "source"
        size, tex = SOURCE_SIZES[kind]
        if kind == "plate":
            return CylinderObject(n, size=(size[0], size[2]), material=_material(n, tex), density=1500,
                                  friction=(1.0, 0.005, 0.0001))
        return BoxObject(n, size=size, material=_material(n, tex), density=1500, friction=(1.0, 0.005, 0.0001))

    def _make_receptacle(self):
        kind = self.spec.receptacle
        size, wall, rgba = RECEPTACLE_SIZES[kind]
        if kind == "lidded_box":
            return LiddedBox("receptacle", size=size, wall=wall, rgba=rgba)
        if kind == "drawer":
            return DrawerCabinet("receptacle", size=size, wall=wall, rgba=rgba)
        return Bin("receptacle", bin_size=size, wall_thickness=wall, transparent_walls=False, use_texture=False,
                   rgba=rgba, density=800.0)

    def _load_model(self):
        super()._load_model()
        robot = self.robots[0].robot_model
        robot.set_base_xpos(robot.base_xpos_offset["table"](TABLE_SIZE[0]))
        if self.visual_max_faces is not None:
            _decimate_visual_meshes([robot, *robot.grippers.values()], int(self.visual_max_faces))
        if self.robocasa_crop is not None:
            import xml.etree.ElementTree as ET

            body = robot.worldbody.find(f".//body[@name='{ROBOCASA_EGO['body']}']")
            if body is None:
                raise ValueError(f"the robot model has no body {ROBOCASA_EGO['body']!r} to mount RoboCasa's camera on")
            pose = {"mode": "fixed", "pos": array_to_string(ROBOCASA_EGO["pos"]),
                    "quat": array_to_string(ROBOCASA_EGO["quat"])}
            ET.SubElement(body, "camera", {"name": ROBOCASA_CAMERA, **pose, "fovy": repr(ROBOCASA_EGO["fovy"])})
            ET.SubElement(body, "camera", {"name": ROBOCASA_CROP_CAMERA, **pose,
                                           **robocasa_crop_intrinsics(*self.robocasa_crop)})
        arena = TableArena(table_full_size=TABLE_SIZE, table_offset=self.table_offset)
        arena.set_origin([0, 0, 0])
        self.source = self._make_source()
        self.receptacle = self._make_receptacle()
        for kind in (self.spec.obj, self.spec.distractor):
            if kind is not None and kind not in OBJECTS:
                raise ValueError(f"{self.spec.id}: unknown object {kind!r}; the suite has {sorted(OBJECTS)}")
        self.obj = OBJECTS[self.spec.obj]("object")
        self.distractor = None if self.spec.distractor is None else OBJECTS[self.spec.distractor]("distractor")
        objects = [self.source, self.receptacle, self.obj] + ([self.distractor] if self.distractor else [])
        self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[robot], mujoco_objects=objects)
        (sx, sy), (rx, ry) = self.spec.source_region, self.spec.receptacle_region
        z = self.table_offset
        sampler = SequentialCompositeSampler("layout")
        sampler.append_sampler(UniformRandomSampler(
            "source_sampler", mujoco_objects=self.source, x_range=sx, y_range=sy, rotation=SOURCE_ROTATION,
            ensure_object_boundary_in_range=False, ensure_valid_placement=True, reference_pos=z, z_offset=0.001,
            rng=self.rng))
        sampler.append_sampler(UniformRandomSampler(
            "receptacle_sampler", mujoco_objects=self.receptacle, x_range=rx, y_range=ry, rotation=RECEPTACLE_ROTATION,
            ensure_object_boundary_in_range=False, ensure_valid_placement=False, reference_pos=z, z_offset=0.001,
            rng=self.rng))
        o = self.spec.object_offset
        sampler.append_sampler(UniformRandomSampler(
            "object_sampler", mujoco_objects=self.obj, x_range=(-o, o), y_range=(-o, o), rotation=None,
            ensure_object_boundary_in_range=False, ensure_valid_placement=False, z_offset=0.002, rng=self.rng),
            sample_args={"reference": self.source.name, "on_top": True})
        if self.distractor is not None:  # drawn after the rest: the other tasks' layouts do not change
            (dx, dy) = self.spec.distractor_region
            sampler.append_sampler(UniformRandomSampler(
                "distractor_sampler", mujoco_objects=self.distractor, x_range=dx, y_range=dy, rotation=None,
                ensure_object_boundary_in_range=False, ensure_valid_placement=False, reference_pos=z,
                z_offset=0.002, rng=self.rng))
        self.placement_initializer = sampler

    def _setup_references(self):
        super()._setup_references()
        m = self.sim.model
        self.obj_body_id = m.body_name2id(self.obj.root_body)
        self.receptacle_body_id = m.body_name2id(self.receptacle.root_body)
        self.source_body_id = m.body_name2id(self.source.root_body)
        self.lid_qpos_addr = (m.get_joint_qpos_addr(self.receptacle.lid_joint)
                              if isinstance(self.receptacle, LiddedBox) else None)
        drawer = isinstance(self.receptacle, DrawerCabinet)
        self.drawer_qpos_addr = m.get_joint_qpos_addr(self.receptacle.drawer_joint) if drawer else None
        # what holds the object: the drawer (it moves on its slide), else the receptacle's own body
        self.container_body_id = m.body_name2id(self.receptacle.drawer_body) if drawer else self.receptacle_body_id
        grippers = self.robots[0].gripper
        ids = lambda names: np.array(sorted(m.geom_name2id(g) for g in names), dtype=np.int64)
        self.hand_geom_ids = ids([g for arm in ("right", "left") for g in grippers[arm].contact_geoms])
        self.obj_geom_ids = ids(self.obj.contact_geoms)
        self.receptacle_geom_ids = ids(self.receptacle.contact_geoms)
        # the can's model says its bottom is 6 cm below its centre, its collision mesh 4.07 cm: place it by the mesh
        def rest_on_surface(obj, geom_ids: np.ndarray, sampler: str) -> float:
            """Place ``obj`` 2 mm above its surface by its collision mesh; -> the mesh's half height."""
            half = float(max(m.geom_size[i][2] for i in geom_ids))
            self.placement_initializer.samplers[sampler].z_offset = 0.002 + half + float(obj.bottom_offset[2])
            return half

        self.obj_half_height = rest_on_surface(self.obj, self.obj_geom_ids, "object_sampler")
        self.obj_radius = float(max(max(m.geom_size[i][:2]) for i in self.obj_geom_ids))  # its mesh's half width
        self.obj_qvel_addr = m.get_joint_qvel_addr(self.obj.joints[0])  # (start, end) of its free joint's 6 dofs
        if self.distractor is not None:
            self.distractor_body_id = m.body_name2id(self.distractor.root_body)
            rest_on_surface(self.distractor, ids(self.distractor.contact_geoms), "distractor_sampler")

    def touching(self, geoms_a: np.ndarray, geoms_b: np.ndarray) -> bool:
        """Whether any active contact joins a geom id of ``geoms_a`` to one of ``geoms_b`` (either order)."""
        d = self.sim.data._data
        n = d.ncon
        if n == 0:
            return False
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        a1, b1 = np.isin(g1, geoms_a), np.isin(g1, geoms_b)
        a2, b2 = np.isin(g2, geoms_a), np.isin(g2, geoms_b)
        return bool(np.any((a1 & b2) | (b1 & a2)))

    def _reset_internal(self):
        super()._reset_internal()
        self._jp_parts = None  # robosuite's reset builds new controllers: the fast step reads those
        for pos, quat, obj in self.placement_initializer.sample().values():
            self.sim.data.set_joint_qpos(obj.joints[0], np.concatenate([np.array(pos), np.array(quat)]))
        if self.lid_qpos_addr is not None:
            self.sim.data.qpos[self.lid_qpos_addr] = LID_OPEN_RAD
        if self.drawer_qpos_addr is not None:
            self.sim.data.qpos[self.drawer_qpos_addr] = DRAWER_OPEN_M
        self.sim.forward()

    def reward(self, action=None) -> float:
        return float(self._check_success())

    # ---------------------------------------------------------------------------------------------- success
    def receptacle_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """(centre (3,), rotation (3, 3)) in the world of what holds the object: the receptacle's body, or for a
        cabinet its drawer (which slides)."""
        d, b = self.sim.data, self.container_body_id
        return np.array(d.body_xpos[b]), np.array(d.body_xmat[b]).reshape(3, 3)

    def receptacle_interior(self) -> tuple[np.ndarray, np.ndarray]:
        """The inner box in the receptacle's frame: (low (3,), high (3,)) — walls, floor top, rim + half the can."""
        size, wall = (self.receptacle.size, self.receptacle.wall) if isinstance(
            self.receptacle, (LiddedBox, DrawerCabinet)) else (self.receptacle.bin_size, self.receptacle.wall_thickness)
        half_obj = self.obj_half_height
        inner = np.asarray(size) / 2 - wall
        low = np.array([-inner[0], -inner[1], -size[2] / 2 + wall])
        high = np.array([inner[0], inner[1], size[2] / 2 + half_obj])
        return low, high

    def object_pos(self) -> np.ndarray:
        return np.array(self.sim.data.body_xpos[self.obj_body_id])

    def object_rot(self) -> np.ndarray:
        """The object's rotation (3, 3) in the world; its third column is the can's axis."""
        return np.array(self.sim.data.body_xmat[self.obj_body_id]).reshape(3, 3)

    def lid_angle(self) -> float | None:
        return None if self.lid_qpos_addr is None else float(self.sim.data.qpos[self.lid_qpos_addr])

    def drawer_opening(self) -> float | None:
        """How far the drawer is pulled out (metres along its slide; None without a drawer)."""
        return None if self.drawer_qpos_addr is None else float(self.sim.data.qpos[self.drawer_qpos_addr])

    def _object_in_receptacle(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The object's centre in the receptacle's frame, and the inner box's (low, high) there."""
        c, rot = self.receptacle_frame()
        return (rot.T @ (self.object_pos() - c), *self.receptacle_interior())

    def success_terms(self) -> dict[str, bool]:
        """The parts of the success check (module docstring), each a bool."""
        local, low, high = self._object_in_receptacle()
        terms = {"in_receptacle": bool(np.all(local >= low) and np.all(local <= high)
                                       and self.touching(self.obj_geom_ids, self.receptacle_geom_ids)),
                 "released": not self.touching(self.obj_geom_ids, self.hand_geom_ids)}
        if self.spec.close_lid:
            terms["lid_closed"] = bool(self.lid_angle() < LID_CLOSED_RAD)
        if self.spec.close_drawer:
            terms["drawer_closed"] = bool(self.drawer_opening() < DRAWER_CLOSED_M)
        return terms

    def _check_success(self) -> bool:
        return all(self.success_terms().values())

    def lay_down(self, heading: float) -> None:
        """Put the object on its side where it stands, its axis along ``heading`` (rad, world frame), at rest 2 mm
        above the surface under it (a test fixture for the expert's top grasp; an episode reaches such a state by
        :meth:`knock_over`). Call ``sim.forward()`` or step afterwards."""
        if not np.isfinite(heading):
            raise ValueError(f"lay_down needs a finite heading, got {heading}")
        pos = self.object_pos()
        pos[2] += self.obj_radius - self.obj_half_height
        from scipy.spatial.transform import Rotation

        # the can's axis onto the world's x, then about the world's z to the heading
        x, y, z, w = (Rotation.from_rotvec([0.0, 0.0, heading]) * Rotation.from_rotvec([0.0, np.pi / 2, 0.0])).as_quat()
        self.sim.data.set_joint_qpos(self.obj.joints[0], np.concatenate([pos, [w, x, y, z]]))
        lo, hi = self.obj_qvel_addr
        self.sim.data.qvel[lo:hi] = 0.0

    def knock_over(self, heading: float, spin: float) -> None:
        """Start the object tipping over towards ``heading`` (rad, a world-frame direction in the table's plane):
        its velocity becomes a rotation at ``spin`` rad/s about the edge of its base on that side, as a push at its
        top would start one; the physics does the rest (a standing can falls for ``spin`` >= ~14, measured; less
        rocks it back). The demonstrations' knock-over disturbance (:class:`gala_exp.synth.sim_demos.Knock`)."""
        if not (np.isfinite(heading) and np.isfinite(spin)):
            raise ValueError(f"knock_over needs a finite heading and spin, got {heading}, {spin}")
        d = np.array([np.cos(heading), np.sin(heading), 0.0])
        axis = np.cross([0.0, 0.0, 1.0], d)  # turning about it tips the top towards d
        up = self.object_rot()
        edge_to_centre = self.obj_half_height * up[:, 2] - self.obj_radius * d
        lo, hi = self.obj_qvel_addr
        qvel = self.sim.data.qvel
        qvel[lo:lo + 3] = spin * np.cross(axis, edge_to_centre)  # a free joint: linear velocity in the world frame,
        qvel[lo + 3:hi] = up.T @ (spin * axis)  # angular velocity in the body's own frame

    # --------------------------------------------------------------------------------------- how far it got
    def can_tilt(self) -> float:
        """The angle (rad) between the object's own up axis and the world's: 0 standing, pi/2 on its side."""
        up = self.object_rot()[:, 2]
        return float(np.arccos(np.clip(up[2], -1.0, 1.0)))

    def progress_terms(self, rest_z: float, terms: dict[str, bool] | None = None) -> dict[str, bool]:
        """What the current state shows of the task's stages (for telling failures apart; success is
        :meth:`success_terms`): ``touched`` (a hand geom touches the object), ``lifted`` (its centre >= LIFT_M above
        ``rest_z``, its height at rest), ``tipped`` (tilted past TIPPED_RAD away from the receptacle: knocked over — a
        can dropped into a bin may fall and land on its side, and that is a success), ``in_receptacle`` (the success
        check's term), and for a closing task ``lid_closed``. ``terms``: this state's :meth:`success_terms`, when the
        caller has them."""
        terms = self.success_terms() if terms is None else terms
        local, low, high = self._object_in_receptacle()
        over = bool(np.all(local[:2] >= low[:2]) and np.all(local[:2] <= high[:2]))  # within its walls, any height
        out = {"touched": self.touching(self.obj_geom_ids, self.hand_geom_ids),
               "lifted": bool(self.object_pos()[2] - rest_z >= LIFT_M),
               "tipped": self.can_tilt() > TIPPED_RAD and not over,
               "in_receptacle": terms["in_receptacle"]}
        if "lid_closed" in terms:
            out["lid_closed"] = terms["lid_closed"]
        return out
