"""MuJoCo scenes of the mini corpus: robosuite's own robot models and the procedural hand, with cameras and lights.

Each builder composes one source's scene from the models the embodiment registry is built from (robosuite's
`Panda` + `Robotiq85GripperBase`, `GR1ArmsOnly` + `FourierLeftHand`/`FourierRightHand`, `InspireRightHand` on a free
wrist, two `ProceduralHand`s) with robosuite's own composition (`MujocoWorldBase`, `add_gripper`, `merge`), then
adds what robosuite's models lack for a dataset: a floor, a table and props, a skybox, lights and the dataset's
cameras. The models are posed kinematically (qpos + `mj_kinematics`), never simulated, so the joint values a
dataset stores are exactly the ones rendered.

Rendering cost. robosuite's meshes are heavy for a 96-128 px CPU render (Inspire hand 225k faces, GR1 627k), so
every mesh above `max_faces` is decimated by vertex clustering (`decimate`) before compiling; at these image sizes
the ~1-3 mm of simplification is below a pixel. Collision geoms (group 0) and sites are hidden; visual geoms are
group 1, the scenery group 2 (`SCENERY_GROUP`), which is what lets a test render the background alone.

Cameras (`Scene.project`, `Scene.intrinsics`, `Scene.extrinsics`) use MuJoCo's pinhole model: vertical field of
view `cam_fovy`, square pixels, principal point at the image centre. Pixel coordinates are (u right, v down) with
pixel (i, j) covering [j, j+1) x [i, i+1); the camera frame of `extrinsics` is OpenCV's (x right, y down,
z forward), i.e. MuJoCo's camera frame (x right, y up, looking along -z) with y and z flipped.

Robot textures are recoloured where robosuite paints them black (the Fourier and Inspire hands): a black hand on a
dark background would carry no visual signal at 96 px. Geometry is untouched.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from gala_exp.batch import SIDES

log = logging.getLogger(__name__)

__all__ = [
    "SCENERY_GROUP",
    "SCENE_BUILDERS",
    "Scene",
    "decimate",
    "gr1_scene",
    "human_scene",
    "inspire_scene",
    "lighten_meshes",
    "look_at",
    "robotiq_scene",
]

#: geom group of floors, tables and props (robot and hand visuals are group 1, collision geoms group 0).
SCENERY_GROUP = 2
#: meshes with more faces than this are decimated before compiling (per mesh).
DEFAULT_MAX_FACES = 2000


def _ensure_gl() -> None:
    """Default to EGL offscreen rendering unless the caller chose a backend (`gl.select_gl_backend` probes EGL,
    then OSMesa). MuJoCo reads MUJOCO_GL once, when it is first imported, so this runs at import of this module."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])


_ensure_gl()


def _fmt(values) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.ravel(values))


# ---------------------------------------------------------------------------------------------------------------
# Mesh decimation
# ---------------------------------------------------------------------------------------------------------------


def _cluster(v: np.ndarray, f: np.ndarray, cell: float, vmin: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Snap vertices to a grid of `cell` metres; -> (cluster id per vertex (V,), surviving faces (F', 3))."""
    key = np.floor((v - vmin) / cell).astype(np.int64)
    dims = key.max(axis=0) + 1
    lin = (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2]  # one int64 per cell: 1-D unique is fast
    uniq, cid = np.unique(lin, return_inverse=True)
    cid = cid.reshape(-1)
    nf = cid[f]
    nf = nf[(nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])]  # collapsed faces go
    s, n = np.sort(nf, axis=1), len(uniq)
    _, first = np.unique((s[:, 0] * n + s[:, 1]) * n + s[:, 2], return_index=True)  # duplicates go, order kept
    return cid, nf[np.sort(first)]


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation to at most `max_faces` faces.

    Args:
        vertices: (V, 3) float; faces: (F, 3) int, indices into vertices.
        max_faces: face budget, >= 4.
    Returns:
        (V', 3) float64 vertices (each the mean of its cluster), (F', 3) int64 faces with F' <= max_faces,
        orientation kept; unchanged copies when F <= max_faces.
    The grid cell is found by bisection on a log scale (a dozen passes at most); the result keeps the silhouette
    to within about one cell, which is all a low-resolution render needs.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise ValueError(f"decimate: vertices must be (V, 3) and faces (F, 3), got {v.shape} and {f.shape}")
    if max_faces < 4:
        raise ValueError(f"decimate: max_faces must be >= 4, got {max_faces}")
    if len(f) <= max_faces:
        return v.copy(), f.copy()
    vmin = v.min(axis=0)
    diag = float(np.linalg.norm(v.max(axis=0) - vmin)) or 1.0
    lo, hi = diag / 4000.0, diag / 2.0
    best = None
    for _ in range(14):
        cell = math.sqrt(lo * hi)
        cid, nf = _cluster(v, f, cell, vmin)
        if len(nf) <= max_faces:
            best, hi = (cid, nf), cell
            if len(nf) >= 0.85 * max_faces:
                break
        else:
            lo = cell
    if best is None:  # even the coarsest grid kept too many faces: take the coarsest one tried
        best = _cluster(v, f, hi, vmin)
    cid, nf = best
    centroid = np.zeros((int(cid.max()) + 1, 3))
    np.add.at(centroid, cid, v)
    centroid /= np.bincount(cid)[:, None]
    used = np.unique(nf)
    remap = np.full(len(centroid), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return centroid[used], remap[nf]


_DECIMATE_VERSION = 1  # bump when `decimate` changes: the disk cache is keyed on it


def _cache_dir() -> Path | None:
    """Where decimated meshes are kept between runs ($GALA_CACHE_DIR, else ~/.cache/gala_exp), None if unwritable."""
    base = Path(os.environ.get("GALA_CACHE_DIR") or Path.home() / ".cache" / "gala_exp") / "decimated_meshes"
    try:
        base.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return base


@lru_cache(maxsize=512)
def _decimated_file(path: str, max_faces: int) -> tuple[str, str, int] | None:
    """(vertex text, face text, original faces) for a heavy mesh file, None when it is light enough.

    Results are cached on disk keyed by the file's path, size and mtime, the budget and `_DECIMATE_VERSION`:
    decimating GR1's meshes costs ~1.5 s per scene build otherwise.
    """
    st = os.stat(path)
    key = hashlib.sha1(f"{path}|{st.st_size}|{st.st_mtime_ns}|{max_faces}|{_DECIMATE_VERSION}".encode()).hexdigest()
    cache = _cache_dir()
    cached = cache / f"{key}.npz" if cache is not None else None
    if cached is not None and cached.is_file():
        try:
            with np.load(cached) as z:
                n = int(z["original_faces"])
                if n <= max_faces:
                    return None
                return _fmt(z["vertices"]), " ".join(map(str, z["faces"].reshape(-1).tolist())), n
        except (OSError, ValueError, KeyError):
            pass  # unreadable cache entry: recompute (and overwrite it)
    import trimesh

    mesh = trimesh.load(path, force="mesh", process=False)
    n = len(mesh.faces)
    v, f = decimate(mesh.vertices, mesh.faces, max_faces)
    if cached is not None:
        tmp = cached.with_name(f".{cached.stem}.tmp-{os.getpid()}.npz")
        try:
            np.savez(tmp, vertices=v, faces=f, original_faces=np.int64(n))
            os.replace(tmp, cached)
        except OSError:
            tmp.unlink(missing_ok=True)
    if n <= max_faces:
        return None
    return _fmt(v), " ".join(map(str, f.reshape(-1).tolist())), n


def lighten_meshes(xml: str, max_faces: int = DEFAULT_MAX_FACES) -> str:
    """MJCF text with every `<mesh file=...>` of more than `max_faces` faces replaced by an inline decimated mesh.

    Paths must be absolute (robosuite's `get_xml()` writes them so). The `scale` attribute still applies, as it
    does to file meshes. Meshes MuJoCo cannot read with trimesh (none in robosuite) are left as they are.
    """
    root = ET.fromstring(xml)
    before = after = 0
    for mesh in root.iter("mesh"):
        path = mesh.get("file")
        if not path:
            continue
        if not os.path.isabs(path):
            raise ValueError(f"lighten_meshes: mesh {mesh.get('name')!r} has a relative path {path!r}; pass MJCF "
                             "with absolute mesh paths (robosuite's get_xml() does)")
        result = _decimated_file(path, int(max_faces))
        if result is None:
            continue
        vert, face, n_before = result
        del mesh.attrib["file"]
        mesh.set("vertex", vert)
        mesh.set("face", face)
        before += n_before
        after += len(face.split()) // 3
    if before:
        log.debug("lighten_meshes: %d -> %d faces", before, after)
    return ET.tostring(root, encoding="unicode")


# ---------------------------------------------------------------------------------------------------------------
# Cameras and the compiled scene
# ---------------------------------------------------------------------------------------------------------------


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> str:
    """MJCF `xyaxes` of a camera at `eye` looking at `target` (image up as close to `up` as possible)."""
    eye, target, up = (np.asarray(x, dtype=np.float64) for x in (eye, target, up))
    forward = target - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError(f"look_at: up {up.tolist()} is parallel to the viewing direction")
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    return _fmt(np.concatenate([right, cam_up]))


@dataclass
class Scene:
    """A compiled MuJoCo scene with its dataset cameras, rendered offscreen.

    Attributes:
        name: source name.
        model, data: `mujoco.MjModel` / `mujoco.MjData`.
        cameras: {dataset camera key (e.g. "observation.images.front"): MuJoCo camera name}.
        height, width: image size of every camera, pixels.
        joints: {role: [MuJoCo joint names]} the builder exposes, e.g. {"arm": [...7], "right": [...]} — the
            end-effector lists follow the embodiment registry's `joint_names` order.
        roots: {side: MuJoCo body name} of each end effector's root body (the registry's root frame).
        free_joints: {side: MuJoCo free joint name} for free-floating wrists.
        prefixes: {side: name prefix} robosuite put in front of each hand's own names ("gripper0_"), so that
            `prefixes[side] + name` is the scene's name of a joint or body of the hand's model file.
    """

    name: str
    model: object
    data: object
    cameras: dict[str, str]
    height: int
    width: int
    joints: dict[str, list[str]] = field(default_factory=dict)
    roots: dict[str, str] = field(default_factory=dict)
    free_joints: dict[str, str] = field(default_factory=dict)
    prefixes: dict[str, str] = field(default_factory=dict)
    _renderer: object = None
    _option: object = None

    def __post_init__(self) -> None:
        import mujoco

        self._qadr = {}
        for role, names in self.joints.items():
            self._qadr[role] = np.array([int(self.model.joint(n).qposadr[0]) for n in names], dtype=np.int64)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        opt.geomgroup[1] = opt.geomgroup[SCENERY_GROUP] = 1  # visuals + scenery; collision geoms hidden
        opt.sitegroup[:] = 0
        self._option = opt

    # -- posing ---------------------------------------------------------------------------------------------------
    def add_joints(self, role: str, names: Sequence[str]) -> None:
        """Expose MuJoCo joints `names` (in that order) as the group `role` of `set_joints`."""
        self.joints[role] = list(names)
        self._qadr[role] = np.array([int(self.model.joint(n).qposadr[0]) for n in names], dtype=np.int64)

    def set_joints(self, role: str, values) -> None:
        """Write `values: (n,)` into the qpos of `joints[role]` (in that order)."""
        if role not in self._qadr:
            raise KeyError(f"scene {self.name!r} has no joint group {role!r}; groups: {list(self._qadr)}")
        values = np.asarray(values, dtype=np.float64).reshape(-1)
        adr = self._qadr[role]
        if values.shape[0] != adr.shape[0]:
            raise ValueError(f"scene {self.name!r}: {role!r} takes {adr.shape[0]} values, got {values.shape[0]}")
        self.data.qpos[adr] = values

    def set_free(self, side: str, position, quat_wxyz) -> None:
        """Place the free-floating wrist of `side`: position (3,) metres, unit quaternion (4,) w x y z."""
        adr = int(self.model.joint(self.free_joints[side]).qposadr[0])
        q = np.asarray(quat_wxyz, dtype=np.float64)
        self.data.qpos[adr:adr + 3] = np.asarray(position, dtype=np.float64)
        self.data.qpos[adr + 3:adr + 7] = q / np.linalg.norm(q)

    def forward(self) -> None:
        """Kinematics only (poses of bodies, cameras and lights); nothing is simulated."""
        import mujoco

        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def body_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        """World pose of a body after `forward()`: (position (3,), rotation (3, 3))."""
        b = self.model.body(body)
        return self.data.xpos[b.id].copy(), self.data.xmat[b.id].reshape(3, 3).copy()

    # -- rendering ------------------------------------------------------------------------------------------------
    def _get_renderer(self):
        if self._renderer is None:
            import mujoco

            self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        return self._renderer

    def render(self, key: str, *, scenery_only: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 RGB from dataset camera `key` (call `forward()` first). `scenery_only` hides the
        robots and hands (group 1): the background a pixel would show without them."""
        import mujoco

        if key not in self.cameras:
            raise KeyError(f"scene {self.name!r} has no camera {key!r}; cameras: {list(self.cameras)}")
        r = self._get_renderer()
        opt = self._option
        if scenery_only:
            opt = mujoco.MjvOption()
            opt.geomgroup[:] = 0
            opt.geomgroup[SCENERY_GROUP] = 1
            opt.sitegroup[:] = 0
        r.update_scene(self.data, camera=self.cameras[key], scene_option=opt)
        return r.render().copy()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- camera models --------------------------------------------------------------------------------------------
    def intrinsics(self, key: str) -> np.ndarray:
        """(3, 3) pinhole matrix K of camera `key`: fy = fx = (H / 2) / tan(fovy / 2), principal point at the centre."""
        cam = self.model.camera(self.cameras[key])
        f = 0.5 * self.height / math.tan(math.radians(float(cam.fovy[0])) / 2.0)
        return np.array([[f, 0.0, self.width / 2.0], [0.0, f, self.height / 2.0], [0.0, 0.0, 1.0]])

    def extrinsics(self, key: str) -> np.ndarray:
        """(4, 4) world -> camera transform (OpenCV camera frame: x right, y down, z forward), after `forward()`."""
        cam = self.model.camera(self.cameras[key])
        pos = self.data.cam_xpos[cam.id]
        rot = self.data.cam_xmat[cam.id].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])  # MuJoCo -> OpenCV axes
        out = np.eye(4)
        out[:3, :3] = rot.T
        out[:3, 3] = -rot.T @ pos
        return out

    def project(self, key: str, points_world) -> tuple[np.ndarray, np.ndarray]:
        """Project world points: (N, 3) -> pixel coordinates (N, 2) (u right, v down) and depth (N,) metres."""
        p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        ext = self.extrinsics(key)
        cam = p @ ext[:3, :3].T + ext[:3, 3]
        uvw = cam @ self.intrinsics(key).T
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = uvw[:, :2] / uvw[:, 2:3]
        return uv, cam[:, 2]


# ---------------------------------------------------------------------------------------------------------------
# Scenery shared by the builders
# ---------------------------------------------------------------------------------------------------------------

_SCENERY_ASSETS = """
<asset>
  <texture name="mini_sky" type="skybox" builtin="gradient" rgb1="0.80 0.85 0.92" rgb2="0.55 0.60 0.68"
           width="64" height="64"/>
  <texture name="mini_floor" type="2d" builtin="checker" rgb1="0.50 0.50 0.52" rgb2="0.44 0.44 0.46"
           width="64" height="64"/>
  <material name="mini_floor" texture="mini_floor" texrepeat="10 10" reflectance="0"/>
  <material name="mini_table" rgba="0.62 0.52 0.40 1" specular="0.1" reflectance="0"/>
  <material name="mini_table_grey" rgba="0.42 0.47 0.53 1" specular="0.1" reflectance="0"/>
  <material name="mini_red" rgba="0.85 0.20 0.15 1" specular="0.3"/>
  <material name="mini_green" rgba="0.20 0.65 0.30 1" specular="0.3"/>
  <material name="mini_blue" rgba="0.20 0.35 0.85 1" specular="0.3"/>
  <material name="mini_yellow" rgba="0.90 0.80 0.20 1" specular="0.3"/>
</asset>
"""


def _scenery(table_center, table_half, props: Sequence[str] = (), table_material: str = "mini_table") -> list[str]:
    """Floor, a table whose top is at table_center[2] + table_half[2], and prop geoms (MJCF strings)."""
    g = f'group="{SCENERY_GROUP}" contype="0" conaffinity="0"'
    out = [
        f'<geom name="mini_floor" type="plane" size="4 4 0.05" material="mini_floor" {g}/>',
        f'<geom name="mini_table" type="box" pos="{_fmt(table_center)}" size="{_fmt(table_half)}" '
        f'material="{table_material}" {g}/>',
    ]
    out += [p.replace("/>", f" {g}/>") for p in props]
    return out


def _lights(key_dir=(-0.3, 0.4, -1.0), fill_dir=(0.5, -0.4, -0.8)) -> list[str]:
    return [
        f'<light name="mini_key" pos="0 0 3" dir="{_fmt(key_dir)}" directional="true" diffuse="0.65 0.65 0.62" '
        'specular="0.15 0.15 0.15" ambient="0.25 0.25 0.25" castshadow="false"/>',
        f'<light name="mini_fill" pos="0 0 3" dir="{_fmt(fill_dir)}" directional="true" diffuse="0.30 0.30 0.34" '
        'specular="0 0 0" castshadow="false"/>',
    ]


def _add(parent: ET.Element, snippets: Sequence[str]) -> None:
    for s in snippets:
        parent.append(ET.fromstring(s))


def _recolor(root: ET.Element, model_prefix: str, names: Sequence[str], rgba) -> None:
    """Set the rgba of the opaque materials `model_prefix + name` (robosuite prefixes every name) whose
    unprefixed name starts with one of `names`."""
    for mat in root.iter("material"):
        name = mat.get("name", "")
        if not name.startswith(model_prefix):
            continue
        rgba_old = [float(x) for x in mat.get("rgba", "1 1 1 1").split()]
        if any(name[len(model_prefix):].startswith(p) for p in names) and rgba_old[3] > 0:
            mat.set("rgba", _fmt(rgba))
            mat.set("specular", "0.35")
            mat.set("shininess", "0.4")


def _compile(name: str, root: ET.Element, cameras: Mapping[str, str], size: tuple[int, int], *,
             max_faces: int, **kw) -> Scene:
    import mujoco

    xml = lighten_meshes(ET.tostring(root, encoding="unicode"), max_faces)
    model = mujoco.MjModel.from_xml_string(xml)
    h, w = size
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), w)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), h)
    model.vis.quality.offsamples = 0  # no MSAA: 1.5-2x faster on llvmpipe; at 96-128 px the aliasing is mild
    model.vis.headlight.ambient[:] = 0.15
    model.vis.headlight.diffuse[:] = 0.25
    model.vis.headlight.specular[:] = 0.0
    data = mujoco.MjData(model)
    scene = Scene(name, model, data, dict(cameras), h, w, **kw)
    scene.forward()
    return scene


def _robosuite():
    """Import robosuite quietly (it logs warnings about optional packages on import)."""
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    import robosuite  # noqa: F401

    for name in ("robosuite_logs", "robosuite"):
        logging.getLogger(name).setLevel(logging.ERROR)
    from robosuite.models import MujocoWorldBase

    return MujocoWorldBase


def _joint_names_under(root: ET.Element, body_name: str) -> list[str]:
    body = root.find(f".//body[@name='{body_name}']")
    if body is None:
        raise KeyError(f"no body {body_name!r} in the composed scene")
    return [j.get("name") for j in body.iter("joint")]


# ---------------------------------------------------------------------------------------------------------------
# Builders
# ---------------------------------------------------------------------------------------------------------------

ROBOTIQ_CAMERAS = ("observation.images.exterior_1_left", "observation.images.wrist_left")


def robotiq_scene(size=(128, 128), *, max_faces: int = DEFAULT_MAX_FACES) -> Scene:
    """robosuite's Panda with a Robotiq 2F-85 (`Robotiq85GripperBase`, 6 joints) over a table, DROID-like.

    Joint groups: "arm" = the 7 Panda joints; "right" = the gripper's 6 joints in the MJCF's order. Root body of
    the gripper: "gripper0_robotiq_85_adapter_link". Cameras: `exterior_1_left` fixed beside the table, looking
    at the workspace; `wrist_left` on the gripper, looking along its approach axis at the fingers.
    """
    MujocoWorldBase = _robosuite()
    from robosuite.models.grippers.robotiq_85_gripper import Robotiq85GripperBase
    from robosuite.models.robots import Panda

    world = MujocoWorldBase()
    robot = Panda()
    gripper = Robotiq85GripperBase()
    robot.add_gripper(gripper)
    robot.set_base_xpos([-0.56, 0.0, 0.8])
    world.merge(robot)
    _add(world.asset, [ET.tostring(e, encoding="unicode") for e in ET.fromstring(_SCENERY_ASSETS)])
    props = [
        '<geom name="mini_cube" type="box" pos="0.05 -0.15 0.825" size="0.025 0.025 0.025" material="mini_red"/>',
        '<geom name="mini_ball" type="sphere" pos="0.12 0.12 0.83" size="0.03" material="mini_blue"/>',
        '<geom name="mini_target" type="cylinder" pos="-0.05 0.25 0.802" size="0.06 0.002" material="mini_green"/>',
    ]
    _add(world.worldbody, _scenery((0.0, 0.0, 0.4), (0.45, 0.6, 0.4), props) + _lights())
    eye = (0.62, 0.70, 1.40)
    _add(world.worldbody, [f'<camera name="mini_exterior_1_left" pos="{_fmt(eye)}" '
                           f'xyaxes="{look_at(eye, (-0.12, 0.0, 1.02))}" fovy="52"/>'])
    adapter = "gripper0_robotiq_85_adapter_link"
    body = world.worldbody.find(f".//body[@name='{adapter}']")
    # Adapter frame: +z is the approach axis (the fingertips sit at z ~ 0.15), fingers close along y. The camera
    # sits off to -x and looks along +z, tilted towards the fingers, like DROID's wrist-mounted camera.
    eye, target = np.array([-0.11, 0.0, -0.02]), np.array([0.0, 0.0, 0.26])
    _add(body, [f'<camera name="mini_wrist_left" pos="{_fmt(eye)}" '
                f'xyaxes="{look_at(eye, target, up=(-1.0, 0.0, 0.0))}" fovy="80"/>'])
    root = world.root
    arm = [f"robot0_joint{i}" for i in range(1, 8)]
    fingers = _joint_names_under(root, adapter)
    cams = {ROBOTIQ_CAMERAS[0]: "mini_exterior_1_left", ROBOTIQ_CAMERAS[1]: "mini_wrist_left"}
    return _compile("robotiq", root, cams, size, max_faces=max_faces,
                    joints={"arm": arm, "right": fingers}, roots={"right": adapter},
                    prefixes={"right": gripper.naming_prefix})


GR1_CAMERAS = ("observation.images.ego_view",)


def gr1_scene(size=(128, 128), *, max_faces: int = DEFAULT_MAX_FACES) -> Scene:
    """robosuite's GR1ArmsOnly with both Fourier hands (`FourierLeftHand`, `FourierRightHand`) at a table.

    Joint groups: "left_arm" / "right_arm" (7 each, shoulder pitch, roll, yaw, elbow pitch, wrist yaw, roll,
    pitch), "left" / "right" (11 hand joints each, MJCF order). Root bodies of the hands: the grippers' first
    bodies. Camera `ego_view` on the head, looking down at the hands, as GR00T's RoboCasa-GR1 ego view.
    """
    MujocoWorldBase = _robosuite()
    from robosuite.models.grippers import FourierLeftHand, FourierRightHand
    from robosuite.models.robots import GR1ArmsOnly

    world = MujocoWorldBase()
    robot = GR1ArmsOnly()
    hands = {"right": FourierRightHand(idn=0), "left": FourierLeftHand(idn=1)}
    for side, hand in hands.items():
        robot.add_gripper(hand, arm_name=robot.eef_name[side])
    robot.set_base_xpos([0.0, 0.0, 0.95])
    world.merge(robot)
    _add(world.asset, [ET.tostring(e, encoding="unicode") for e in ET.fromstring(_SCENERY_ASSETS)])
    top = 0.98
    props = [
        f'<geom name="mini_can" type="cylinder" pos="0.42 -0.12 {top + 0.06}" size="0.03 0.06" material="mini_red"/>',
        f'<geom name="mini_ball" type="sphere" pos="0.40 0.15 {top + 0.035}" size="0.035" material="mini_yellow"/>',
        f'<geom name="mini_plate" type="cylinder" pos="0.50 0.0 {top + 0.004}" size="0.09 0.004" '
        'material="mini_blue"/>',
    ]
    _add(world.worldbody, _scenery((0.55, 0.0, top / 2), (0.33, 0.7, top / 2), props) + _lights())
    for hand in hands.values():
        _recolor(world.root, hand.naming_prefix, ("r_", "l_"), (0.30, 0.30, 0.33, 1.0))
    head = world.worldbody.find(".//body[@name='robot0_head_pitch']")
    eye = np.array([0.15, 0.0, 0.09])  # in front of the face mesh (robosuite's own head camera sits at 0.13)
    _add(head, [f'<camera name="mini_ego_view" pos="{_fmt(eye)}" '
                f'xyaxes="{look_at(eye, eye + np.array([0.6, 0.0, -0.8]))}" fovy="70"/>'])
    root = world.root
    joints, roots, prefixes = {}, {}, {}
    for side, s in (("left", "l"), ("right", "r")):
        joints[f"{side}_arm"] = [f"robot0_{s}_{n}" for n in ("shoulder_pitch", "shoulder_roll", "shoulder_yaw",
                                                             "elbow_pitch", "wrist_yaw", "wrist_roll", "wrist_pitch")]
        hand_root = hands[side].root_body
        joints[side] = _joint_names_under(root, hand_root)
        roots[side] = hand_root
        prefixes[side] = hands[side].naming_prefix
    return _compile("gr1", root, {GR1_CAMERAS[0]: "mini_ego_view"}, size, max_faces=max_faces,
                    joints=joints, roots=roots, prefixes=prefixes)


INSPIRE_CAMERAS = ("observation.images.front",)


def inspire_scene(size=(128, 128), *, max_faces: int = 1500) -> Scene:
    """robosuite's `InspireRightHand` on a free-floating wrist in front of a camera.

    The hand's root body ("gripper0_right_hand") hangs from a body "mini_wrist" with a free joint; the free joint
    places that frame, i.e. the hand's root frame, directly (`Scene.set_free("right", p, q)`). Joint group
    "right": the hand's 12 joints in MJCF order. Camera `front` looks at the hand's workspace around
    `INSPIRE_WORKSPACE_CENTER`.
    """
    MujocoWorldBase = _robosuite()
    from robosuite.models.grippers import InspireRightHand

    world = MujocoWorldBase()
    hand = InspireRightHand()
    _add(world.worldbody, ['<body name="mini_wrist" pos="0 0 1.0"><freejoint name="mini_wrist_free"/></body>'])
    world.merge(hand, merge_body="mini_wrist")
    _add(world.asset, [ET.tostring(e, encoding="unicode") for e in ET.fromstring(_SCENERY_ASSETS)])
    props = [
        '<geom name="mini_ball" type="sphere" pos="0.05 0.10 0.795" size="0.035" material="mini_red"/>',
        '<geom name="mini_block" type="box" pos="-0.08 -0.12 0.79" size="0.03 0.03 0.03" material="mini_green"/>',
    ]
    _add(world.worldbody, _scenery((0.0, 0.0, 0.38), (0.4, 0.5, 0.38), props) + _lights())
    _recolor(world.root, hand.naming_prefix, ("r_",), (0.55, 0.56, 0.60, 1.0))
    center = np.asarray(INSPIRE_WORKSPACE_CENTER)
    eye, target = center + np.array([0.45, 0.0, 0.16]), center + np.array([0.0, 0.0, 0.05])
    _add(world.worldbody, [f'<camera name="mini_front" pos="{_fmt(eye)}" '
                           f'xyaxes="{look_at(eye, target)}" fovy="50"/>'])
    root = world.root
    hand_root = hand.root_body
    return _compile("inspire", root, {INSPIRE_CAMERAS[0]: "mini_front"}, size, max_faces=max_faces,
                    joints={"right": _joint_names_under(root, hand_root)}, roots={"right": hand_root},
                    free_joints={"right": "mini_wrist_free"}, prefixes={"right": hand.naming_prefix})


#: Where the Inspire wrist moves (world frame, metres): the centre the front camera looks at.
INSPIRE_WORKSPACE_CENTER = (0.0, 0.0, 1.0)

HUMAN_CAMERAS = ("observation.images.ego_view",)
#: Human scene: the head camera (egocentric, as in the human videos GALA uses) and the table top height.
HUMAN_CAMERA_EYE = (0.08, 0.0, 1.22)
HUMAN_CAMERA_TARGET = (0.38, 0.0, 0.86)


def human_scene(size=(128, 128), *, max_faces: int = DEFAULT_MAX_FACES) -> Scene:
    """Two `ProceduralHand`s ("left_", "right_" prefixes, free wrists) over a table, seen by an egocentric camera.

    Joint groups: "left" / "right" = the hand's 20 joints (`procedural_hand.JOINT_NAMES` order); free joints
    "<side>_wrist_free"; root bodies the hands' wrist bodies.
    """
    from gala_exp.embodiments.procedural_hand import ProceduralHand

    hands = {side: ProceduralHand(side) for side in SIDES}
    parts = {side: h.mjcf_body(f"{side}_") for side, h in hands.items()}
    props = [
        '<geom name="mini_ball" type="sphere" pos="0.46 -0.10 0.815" size="0.035" material="mini_red"/>',
        '<geom name="mini_target" type="cylinder" pos="0.50 0.12 0.782" size="0.05 0.002" material="mini_green"/>',
        '<geom name="mini_block" type="box" pos="0.30 0.20 0.805" size="0.025 0.025 0.025" material="mini_yellow"/>',
    ]
    scenery = "\n".join(_scenery((0.40, 0.0, 0.39), (0.35, 0.6, 0.39), props, "mini_table_grey") + _lights())
    assets = "".join(ET.tostring(e, encoding="unicode") for e in ET.fromstring(_SCENERY_ASSETS))
    xml = f"""<mujoco model="mini_human">
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <default>{''.join(p.default for p in parts.values())}</default>
  <asset>{assets}{''.join(p.asset for p in parts.values())}</asset>
  <worldbody>
    {scenery}
    <camera name="mini_ego_view" pos="{_fmt(HUMAN_CAMERA_EYE)}"
            xyaxes="{look_at(HUMAN_CAMERA_EYE, HUMAN_CAMERA_TARGET)}" fovy="52"/>
    {''.join(p.body for p in parts.values())}
  </worldbody>
</mujoco>"""
    root = ET.fromstring(xml)
    joints = {side: [f"{side}_{n}" for n in h.joint_names] for side, h in hands.items()}
    roots = {side: f"{side}_{h.body_names[0]}" for side, h in hands.items()}
    free = {side: f"{side}_wrist_free" for side in hands}
    return _compile("human", root, {HUMAN_CAMERAS[0]: "mini_ego_view"}, size, max_faces=max_faces,
                    joints=joints, roots=roots, free_joints=free, prefixes={s: f"{s}_" for s in hands})


SCENE_BUILDERS = {"human": human_scene, "robotiq": robotiq_scene, "gr1": gr1_scene, "inspire": inspire_scene}
