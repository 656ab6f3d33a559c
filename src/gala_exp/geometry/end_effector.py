"""Robot end-effector point clouds from URDF/MJCF models (App. A-b, eq. 17-19).

Nothing here is specific to one robot: a model file (or text) goes in, a batched, differentiable
``q (B, J) -> points (B, N, 3)`` map comes out. Which state becomes which ``q`` is the embodiment registry's job
(``gala_exp.embodiments``).

::

    model (MJCF | URDF) ──parse──> kinematic tree ──> pytorch_kinematics.Chain ──> _Kinematics (batched FK)
                          └──────> link geometry (meshes + primitives, one merged trimesh per link)
                                      └─ sample once (eq. 17): bank_points (M, 3) in link frames,
                                         bank_links (M,), N_l ∝ link area, Σ N_l = bank_size (default 4N)

    q (B, J) ──FK──> link_transforms (B, L, 4, 4) ──per link──> T·s̄ (eq. 18)
             ──union over links (eq. 19)──> posed_bank (B, M, 3) ──resample N per frame──> (B, N, 3), root frame
             (draw="stratified": N bank indices drawn first, one per stratum, and only those posed)

Banks and the per-frame resample (App. A-b: "resample the resulting set to N = 1024 points")
---------------------------------------------------------------------------------------------
The bank oversamples the surface, ``bank_size = BANK_OVERSAMPLE * n_points`` by default, and every call draws a
fresh subset of N of the M bank points per cloud from the caller's ``torch.Generator``, on the device the end
effector lives on. Human clouds are drawn from the mesh anew every frame (``mesh_sampling.sample_surface``); with a
bank of exactly N points every robot frame would show the same surface points, so a robot start/goal pair that did
not move would have a Chamfer distance of exactly 0 where a human pair has the sampling floor. With M = kN two
draws share a fraction 1/k of their points, so the floor is about (1 - 1/k) of an independent resample's: 0.75 at
k = 4.

Why the subset is area-uniform: the bank gives link l N_l ∝ A_l points (largest remainder, eq. 17) and samples them
area-uniformly within the link (faces by area, uniform inside a face), in the random order of independent draws,
so every bank point stands for about the same area A / M.

The per-frame draw (``point_cloud(..., draw=)``). ``"uniform"``, the default: a uniform subset of N of the M posed
bank points (the N smallest of M uniform keys, by ``topk``); its per-link counts are multivariate hypergeometric,
mean N N_l / M and variance N p (1 - p) (M - N) / (M - 1), inside the binomial of an independent area-weighted
sample. It is the random stream the published zoo entries were trained and measured with (their cards'
metrics move by ~5% under another draw), so it stays the default until they are republished. ``"stratified"``
(M = kN): the bank, in its order (grouped by link), is cut into N strata of k consecutive points, and each cloud
takes one point of each stratum, uniformly and independently (``stratified_indices``: two random bits per point at
k = 4). Every bank point is in a cloud with probability exactly 1/k, as in a uniform subset; a stratum inside link
l gives that link exactly one point, so a cloud's per-link count is N_l / k (eq. 17's area allocation at N) up to
the few strata that straddle a link boundary (each adds one point to one of its two links, with probabilities in
proportion to its points in each). Given its link, a drawn point is one of k independent area-uniform samples of
that link chosen at random: area-uniform. Only the N drawn points are posed (``pose_bank_points``: coordinate
planes, link by link), not the M: drawing keys for all M is most of a uniform cloud's cost, and the stratified
draw is 31x faster (``bench/geometry.py``). On the CPU without a graph, FK and the posing of the drawn points
(either draw) run as compiled kernels (``gala_exp.geometry._kernels``) with the same random stream and the same
sums in the same order as the torch path, which other devices and a graph run.
tests/geometry/test_end_effector.py checks both draws' counts and distributions, and the stratified inclusion
frequencies (chi-square). ``bank_size == n_points`` stays the deterministic special case of either (the whole
bank, in bank order, every time).

Conventions
-----------
* **Frames.** Every transform is relative to the end effector's *root* frame (the root body/link frame), not the
  model's world: the root's own pose and joints (e.g. a free joint on a robosuite hand) play no part.
* **Joints.** ``joint_names`` lists every movable joint strictly below the root, in document order (for MJCF that is
  MuJoCo's joint id order). Hinge/revolute/continuous and slide/prismatic joints are supported; ball, free, planar
  and floating joints raise. Coupled (mimic / tendon / equality) joints are independent entries: mapping actuated
  values onto them is the embodiment's business. MJCF joint ``ref`` is honoured as MuJoCo does (the model pose is at
  ``q = ref``). Unnamed MJCF joints are called ``joint<id>``.
* **Links.** Link names are the model's body/link names verbatim (robosuite's ``gripper0_`` prefix included where
  the text has it; unnamed MJCF bodies are called ``body<id>``). By default every body/link under (and including)
  the root that carries geometry of ``mesh_group`` is a link.
* **Which geoms are "collision" (MJCF).** A geom is *visual* iff ``contype == 0 and conaffinity == 0`` after
  compilation (it can never collide), *collision* otherwise. This is the one rule both robosuite (visual geoms:
  ``group="1" contype="0" conaffinity="0"``; Panda's fingers collide with ``contype="0" conaffinity="1"``) and
  MuJoCo Menagerie (``class="visual"``) follow; ``group`` numbers differ between them and are not used. For URDF,
  ``<collision>`` vs ``<visual>`` elements.
* **Primitives.** Boxes, spheres, ellipsoids, capsules and cylinders become trimesh primitives (icosphere
  subdivision 3, 64 sections), so their sampled points lie within ~0.5 % of the radius of the analytic surface.
* **Units.** Metres, as in the model. MJCF angles (joint ranges, euler/axisangle) follow MuJoCo's compiler, i.e.
  degrees unless the file says ``<compiler angle="radian">`` — robosuite's gripper files rely on robosuite's world
  for that, so ``gala_exp.embodiments`` reads them with radians set.

Why the kinematic tree is built here rather than by ``pytorch_kinematics.build_chain_from_mjcf/urdf``: the MJCF
builder of pytorch-kinematics 0.10 rotates a hinge about the body origin, ignoring the joint's ``pos`` (MuJoCo
rotates about ``pos``), and refuses bodies with several joints; building both formats' trees from one neutral
description keeps one code path. The FK runs over the ``Chain``'s frames in :class:`_Kinematics` (coordinate
planes, 4-5x faster than ``Chain.forward_kinematics_tensor`` on a CPU, ``bench/geometry.py``); the tests hold it to
the ``Chain`` (values and gradients) and to MuJoCo's own ``mj_kinematics``.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from gala_exp.geometry.rotations import euler_xyz_to_matrix, quaternion_to_matrix

__all__ = ["BANK_OVERSAMPLE", "DRAWS", "MESH_GROUPS", "EndEffector", "clear_cache"]

#: Accepted values of ``mesh_group``.
MESH_GROUPS: tuple[str, ...] = ("collision", "visual")

#: Default bank size as a multiple of ``n_points`` (App. A-b: pre-sample per-link banks, eq. 17, then "resample the
#: resulting set" to N every frame): ``bank_size=None`` means ``BANK_OVERSAMPLE * n_points``. The data configs carry
#: their own value (``data.bank_oversample``, read by ``data.clouds.CloudBuilder``).
BANK_OVERSAMPLE = 4
#: the per-frame draws of ``EndEffector.point_cloud`` (module docstring, "The per-frame draw")
DRAWS = ("uniform", "stratified")

_SPHERE_SUBDIVISIONS = 3
_CYLINDER_SECTIONS = 64

# Built end effectors, keyed by (format, source identity, build arguments); see ``clear_cache``.
_CACHE: dict[tuple, "EndEffector"] = {}


def clear_cache() -> None:
    """Forget every end effector built so far (they are cached in memory per source and arguments)."""
    _CACHE.clear()


# ----------------------------------------------------------------------------------------------------------------
# A neutral description of a kinematic tree with geometry, filled by the MJCF and URDF readers.


@dataclass
class _Joint:
    name: str
    kind: str  # "revolute" | "prismatic"
    axis: np.ndarray  # (3,) unit, in the body frame
    pos: np.ndarray  # (3,) pivot in the body frame (MJCF joint pos; zero for URDF)
    limits: tuple[float, float]
    ref: float = 0.0  # q at which the model pose holds (MJCF ref / qpos0)


@dataclass
class _Body:
    name: str
    parent: int  # index into the body list, -1 for the root
    offset: np.ndarray  # (4, 4) pose in the parent frame at q = ref
    joints: list[_Joint] = field(default_factory=list)  # applied in order, as MuJoCo does
    geoms: list = field(default_factory=list)  # trimesh.Trimesh in the body frame, of the selected group
    all_group_counts: dict = field(default_factory=dict)  # mesh_group -> number of geoms (for error messages)


def _pose(rot: np.ndarray | None = None, pos: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if rot is not None:
        T[:3, :3] = rot
    if pos is not None:
        T[:3, 3] = pos
    return T


def _quat_rotation(q: np.ndarray) -> np.ndarray:
    """A MuJoCo (w, x, y, z) quaternion (any norm) -> (3, 3) float64 numpy rotation, by ``rotations``' conversion."""
    return quaternion_to_matrix(torch.as_tensor(np.asarray(q, dtype=np.float64))).numpy()


def _euler_rotation(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw (fixed axes x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)) -> (3, 3) float64 numpy rotation."""
    return euler_xyz_to_matrix(torch.as_tensor(np.asarray(rpy, dtype=np.float64))).numpy()


def _primitive(kind: str, size: np.ndarray):
    """A trimesh primitive centred at the origin, long axis z (MuJoCo's and URDF's convention)."""
    import trimesh

    if kind == "box":  # size = half extents
        return trimesh.creation.box(extents=2.0 * np.asarray(size[:3], dtype=np.float64))
    if kind == "sphere":
        return trimesh.creation.icosphere(subdivisions=_SPHERE_SUBDIVISIONS, radius=float(size[0]))
    if kind == "ellipsoid":
        m = trimesh.creation.icosphere(subdivisions=_SPHERE_SUBDIVISIONS, radius=1.0)
        m.apply_scale(np.asarray(size[:3], dtype=np.float64))
        return m
    if kind == "capsule":  # size = (radius, half length of the cylinder part)
        return trimesh.creation.capsule(height=2.0 * float(size[1]), radius=float(size[0]),
                                        count=[_CYLINDER_SECTIONS, _CYLINDER_SECTIONS // 2])
    if kind == "cylinder":  # size = (radius, half length)
        return trimesh.creation.cylinder(radius=float(size[0]), height=2.0 * float(size[1]),
                                         sections=_CYLINDER_SECTIONS)
    raise ValueError(f"unsupported primitive {kind!r}")


# ----------------------------------------------------------------------------------------------------------------
# Source handling.


def _looks_like_xml(source: str) -> bool:
    return source.lstrip().startswith("<")


def _read_source(source, base_dir) -> tuple[str, Path | None, tuple]:
    """-> (text, directory relative paths resolve against, cache identity)."""
    if isinstance(source, (str, os.PathLike)) and not (isinstance(source, str) and _looks_like_xml(source)):
        path = Path(source).expanduser().resolve()
        if not path.is_file():
            raise FileNotFoundError(f"model file not found: {path}")
        st = path.stat()
        return path.read_text(), (Path(base_dir).resolve() if base_dir else path.parent), (
            "path", str(path), st.st_mtime_ns, st.st_size)
    if not isinstance(source, str):
        raise TypeError(f"source must be a file path or model text, got {type(source).__name__}")
    base = Path(base_dir).resolve() if base_dir else None
    return source, base, ("text", hashlib.sha256(source.encode()).hexdigest(), str(base))


def _check_mesh_group(mesh_group: str) -> None:
    if mesh_group not in MESH_GROUPS:
        raise ValueError(f"unknown mesh_group {mesh_group!r}; expected one of {MESH_GROUPS}")


def _resolve_mjcf_assets(text: str, base: Path | None) -> str:
    """Make every asset file path in MJCF text absolute (MuJoCo's rules), checking that each file exists.

    A relative ``file`` resolves against ``<compiler meshdir>`` (meshes, skins) or ``texturedir`` (textures, height
    fields), else ``assetdir``, themselves relative to ``base`` (the model file's directory). Returns the text
    unchanged when every path is already absolute.
    """
    root = ET.fromstring(text)
    dirs = {"meshdir": None, "texturedir": None, "assetdir": None}
    for comp in root.iter("compiler"):
        for k in dirs:
            if comp.get(k) is not None:
                dirs[k] = comp.get(k)
    changed = False
    for tag, dir_key in (("mesh", "meshdir"), ("skin", "meshdir"), ("texture", "texturedir"),
                         ("hfield", "texturedir")):
        for el in root.iter(tag):
            f = el.get("file")
            if f is None:
                continue
            p = Path(f)
            if not p.is_absolute():
                sub = dirs[dir_key] if dirs[dir_key] is not None else dirs["assetdir"]
                sub_p = Path(sub) if sub is not None else Path()
                if base is None and not sub_p.is_absolute():
                    raise ValueError(f"MJCF text references the relative {tag} file {f!r} (name "
                                     f"{el.get('name')!r}); pass the model's file path, or base_dir= to resolve it")
                p = (sub_p if sub_p.is_absolute() else base / sub_p) / p
                el.set("file", str(p))
                changed = True
            if not p.is_file():
                raise FileNotFoundError(f"MJCF {tag} {el.get('name')!r}: file not found: {p}")
    if not changed:
        return text
    if root.find(".//include") is not None:
        raise ValueError("MJCF with both <include> and relative asset paths is not supported; make the paths "
                         "absolute")
    for comp in root.iter("compiler"):  # paths are absolute now; directories would only confuse
        for k in dirs:
            comp.attrib.pop(k, None)
    return ET.tostring(root, encoding="unicode")


# ----------------------------------------------------------------------------------------------------------------
# MJCF reader: compile with MuJoCo (defaults, scales, fromto, mesh files all resolved by MuJoCo itself), then read
# the compiled tree and geoms.


def _mjcf_tree(text: str, base: Path | None, root: str | None, mesh_group: str) -> tuple[list[_Body], list[str]]:
    """-> (bodies in MuJoCo's depth-first order, root first; movable joint names in MuJoCo's joint id order)."""
    import mujoco
    import trimesh

    text = _resolve_mjcf_assets(text, base)
    try:
        m = mujoco.MjModel.from_xml_string(text)
    except ValueError as e:  # MuJoCo reports XML and compile errors as ValueError
        raise ValueError(f"MuJoCo could not compile the MJCF: {e}") from None

    names = [m.body(i).name for i in range(m.nbody)]
    if m.nbody < 2:
        raise ValueError("the MJCF has no body below the world")
    if root is None:
        root_id = 1
    else:
        if root not in names[1:]:
            raise KeyError(f"root body {root!r} not in the MJCF; bodies: {[n for n in names[1:] if n]}")
        root_id = names.index(root)

    # MuJoCo numbers bodies in depth-first pre-order, so one pass finds the subtree.
    index = {root_id: 0}
    for b in range(root_id + 1, m.nbody):
        if int(m.body_parentid[b]) in index:
            index[b] = len(index)
    type_names = {mujoco.mjtGeom.mjGEOM_BOX: "box", mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
                  mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule", mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
                  mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid", mujoco.mjtGeom.mjGEOM_MESH: "mesh"}

    bodies: list[_Body] = []
    for b, i in index.items():
        name = names[b] or f"body{b}"
        offset = np.eye(4) if b == root_id else _pose(_quat_rotation(m.body_quat[b]), m.body_pos[b])
        parent = -1 if b == root_id else index[int(m.body_parentid[b])]
        body = _Body(name=name, parent=parent, offset=offset)
        if b != root_id:  # the root's own joints (e.g. a free joint) do not move it relative to itself
            for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
                jt = int(m.jnt_type[j])
                jname = m.joint(j).name or f"joint{j}"
                if jt == mujoco.mjtJoint.mjJNT_HINGE:
                    kind = "revolute"
                elif jt == mujoco.mjtJoint.mjJNT_SLIDE:
                    kind = "prismatic"
                else:
                    raise ValueError(f"joint {jname!r} of body {name!r} is a ball or free joint; only hinge and "
                                     "slide joints are supported below the end effector's root")
                lim = (float(m.jnt_range[j, 0]), float(m.jnt_range[j, 1])) if m.jnt_limited[j] else (
                    -math.inf, math.inf)
                body.joints.append(_Joint(jname, kind, np.array(m.jnt_axis[j], dtype=np.float64),
                                          np.array(m.jnt_pos[j], dtype=np.float64), lim,
                                          float(m.qpos0[m.jnt_qposadr[j]])))
        bodies.append(body)

    for g in range(m.ngeom):
        b = int(m.geom_bodyid[g])
        if b not in index:
            continue
        group = "visual" if (m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0) else "collision"
        body = bodies[index[b]]
        body.all_group_counts[group] = body.all_group_counts.get(group, 0) + 1
        if group != mesh_group:
            continue
        gt = int(m.geom_type[g])
        if gt not in type_names:
            raise ValueError(f"geom {m.geom(g).name or g!r} of body {body.name!r} has unsupported type "
                             f"{mujoco.mjtGeom(gt).name}; pass links= to leave that body out")
        if type_names[gt] == "mesh":
            mid = int(m.geom_dataid[g])
            va, vn = int(m.mesh_vertadr[mid]), int(m.mesh_vertnum[mid])
            fa, fn = int(m.mesh_faceadr[mid]), int(m.mesh_facenum[mid])
            # mesh_face indexes the mesh's own vertices; MuJoCo has re-centred them, and geom_pos/quat carry the
            # compensating offset, so geom pose ∘ mesh_vert is the body-frame surface.
            mesh = trimesh.Trimesh(np.array(m.mesh_vert[va:va + vn], dtype=np.float64),
                                   np.array(m.mesh_face[fa:fa + fn], dtype=np.int64), process=False)
        else:
            mesh = _primitive(type_names[gt], np.array(m.geom_size[g], dtype=np.float64))
        mesh.apply_transform(_pose(_quat_rotation(m.geom_quat[g]), m.geom_pos[g]))
        body.geoms.append(mesh)
    # Bodies are in pre-order and each body's joints are consecutive, so this is MuJoCo's joint id order.
    return bodies, [j.name for b in bodies for j in b.joints]


# ----------------------------------------------------------------------------------------------------------------
# URDF reader.


def _floats(s: str | None, n: int, default: Sequence[float]) -> np.ndarray:
    if s is None:
        return np.array(default, dtype=np.float64)
    v = np.array([float(x) for x in s.split()], dtype=np.float64)
    if v.size != n:
        raise ValueError(f"expected {n} numbers, got {s!r}")
    return v


def _urdf_origin(el) -> np.ndarray:
    o = el.find("origin") if el is not None else None
    if o is None:
        return np.eye(4)
    return _pose(_euler_rotation(_floats(o.get("rpy"), 3, (0, 0, 0))), _floats(o.get("xyz"), 3, (0, 0, 0)))


def _resolve_urdf_mesh(filename: str, base: Path | None) -> Path:
    """``package://pkg/rel`` -> the first of ``<dir>/pkg/rel`` or ``<dir>/rel`` that exists, for ``<dir>`` the URDF's
    directory and its ancestors; ``file://`` stripped; relative paths against the URDF's directory."""
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, rel = rest.partition("/")
        if base is None:
            raise ValueError(f"URDF text references {filename!r}; pass the URDF's file path, or base_dir=")
        candidates = [d / c for d in (base, *base.parents) for c in (Path(pkg) / rel, Path(rel))]
        for c in candidates:
            if c.is_file():
                return c
        raise FileNotFoundError(f"URDF mesh {filename!r} not found; looked for {candidates[0]} and "
                                f"{candidates[1]} under {base} and its parents")
    p = Path(filename)
    if not p.is_absolute():
        if base is None:
            raise ValueError(f"URDF text references the relative mesh {filename!r}; pass the file path, or base_dir=")
        p = base / p
    if not p.is_file():
        raise FileNotFoundError(f"URDF mesh file not found: {p}")
    return p


def _urdf_geometry(el, base: Path | None, link: str):
    import trimesh

    geo = el.find("geometry")
    if geo is None or len(geo) == 0:
        raise ValueError(f"URDF link {link!r} has a <{el.tag}> without <geometry>")
    g = geo[0]
    if g.tag == "box":
        mesh = _primitive("box", 0.5 * _floats(g.get("size"), 3, (0, 0, 0)))
    elif g.tag == "sphere":
        mesh = _primitive("sphere", np.array([float(g.get("radius"))]))
    elif g.tag == "cylinder":
        mesh = _primitive("cylinder", np.array([float(g.get("radius")), 0.5 * float(g.get("length"))]))
    elif g.tag == "capsule":  # not in the URDF standard but common (e.g. in MuJoCo's and Drake's dialects)
        mesh = _primitive("capsule", np.array([float(g.get("radius")), 0.5 * float(g.get("length"))]))
    elif g.tag == "mesh":
        path = _resolve_urdf_mesh(g.get("filename", ""), base)
        try:
            mesh = trimesh.load(str(path), force="mesh", process=False)
        except Exception as e:  # trimesh raises assorted errors for unreadable files
            raise ValueError(f"could not read URDF mesh {path}: {e}") from None
        mesh = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces), process=False)
        mesh.apply_scale(_floats(g.get("scale"), 3, (1, 1, 1)))
    else:
        raise ValueError(f"URDF link {link!r}: unsupported geometry <{g.tag}>")
    mesh.apply_transform(_urdf_origin(el))
    return mesh


def _urdf_tree(text: str, base: Path | None, root: str | None, mesh_group: str) -> tuple[list[_Body], list[str]]:
    """-> (links in depth-first order from the root, children in document order; movable joint names in the
    order of the file's ``<joint>`` elements)."""
    xml = ET.fromstring(text)
    if xml.tag != "robot":
        raise ValueError(f"not a URDF: the top element is <{xml.tag}>, expected <robot>")
    links = {el.get("name"): el for el in xml.findall("link")}
    joints = xml.findall("joint")
    children = {j.find("child").get("link") for j in joints}
    if root is None:
        roots = [n for n in links if n not in children]
        if len(roots) != 1:
            raise ValueError(f"the URDF has {len(roots)} root links {roots}; pass root=")
        root = roots[0]
    elif root not in links:
        raise KeyError(f"root link {root!r} not in the URDF; links: {list(links)}")

    by_parent: dict[str, list] = {}
    for j in joints:
        by_parent.setdefault(j.find("parent").get("link"), []).append(j)

    # Depth-first pre-order from the root, children in document order (the order MuJoCo would number them).
    bodies: list[_Body] = []
    order: list[tuple[int, str, object]] = []  # (body index, link name, joint element or None)

    def visit(link: str, parent: int, joint_el) -> None:
        order.append((len(bodies), link, joint_el))
        offset = np.eye(4) if joint_el is None else _urdf_origin(joint_el)
        bodies.append(_Body(name=link, parent=parent, offset=offset))
        me = len(bodies) - 1
        for j in by_parent.get(link, []):
            visit(j.find("child").get("link"), me, j)

    visit(root, -1, None)

    joint_doc_order = {id(j): k for k, j in enumerate(joints)}
    movable = []
    for i, link, j in order:
        el = links.get(link)
        if el is None:
            raise ValueError(f"URDF joint {j.get('name')!r} names the child link {link!r}, which is not defined")
        for g_el in el.findall(mesh_group):
            bodies[i].geoms.append(_urdf_geometry(g_el, base, link))
        for grp in MESH_GROUPS:
            bodies[i].all_group_counts[grp] = len(el.findall(grp))
        if j is None:
            continue
        jtype, jname = j.get("type"), j.get("name")
        if jtype == "fixed":
            continue
        if jtype not in ("revolute", "continuous", "prismatic"):
            raise ValueError(f"URDF joint {jname!r} has type {jtype!r}; supported: revolute, continuous, prismatic, "
                             "fixed")
        ax_el = j.find("axis")
        axis = _floats(ax_el.get("xyz") if ax_el is not None else None, 3, (1, 0, 0))
        if np.linalg.norm(axis) == 0:
            raise ValueError(f"URDF joint {jname!r} has a zero axis")
        axis = axis / np.linalg.norm(axis)
        lim_el = j.find("limit")
        if jtype == "continuous":
            lim = (-math.inf, math.inf)
        else:
            lim = (float(lim_el.get("lower", 0.0)) if lim_el is not None else 0.0,
                   float(lim_el.get("upper", 0.0)) if lim_el is not None else 0.0)
        kind = "prismatic" if jtype == "prismatic" else "revolute"
        bodies[i].joints.append(_Joint(jname, kind, axis, np.zeros(3), lim))
        movable.append((joint_doc_order[id(j)], i))
    # joint_names follow the file's <joint> order; the tree walk above may visit them in another order.
    return bodies, [bodies[i].joints[0].name for _, i in sorted(movable)]


# ----------------------------------------------------------------------------------------------------------------
# Tree -> pytorch_kinematics Chain.


def _build_chain(bodies: list[_Body]):
    """-> (pk.Chain in float64, frame index of every body (list), pk's joint order (list of names)).

    A body with joints k = 1..n becomes a run of frames (MuJoCo's rule: hinge k rotates about its pivot p_k)::

        parent ─[offset · T(p_1)]─> joint 1 ─[T(-p_1) · T(p_2)]─> joint 2 ... ─[T(-p_n)]─> body frame

    where each pytorch-kinematics frame applies ``static offset @ joint motion``.
    """
    import pytorch_kinematics as pk
    import pytorch_kinematics.transforms as tf

    dt = torch.float64

    def mat(T):
        return tf.Transform3d(matrix=torch.as_tensor(T, dtype=dt))

    frames: list = [None] * len(bodies)
    for i, b in enumerate(bodies):
        if b.parent < 0:
            frames[i] = pk.Frame(b.name, link=pk.Link(b.name, offset=None), joint=pk.Joint(dtype=dt))
            continue
        attach = frames[b.parent]
        pending = b.offset
        for j in b.joints:
            fname = f"{b.name}::{j.name}"
            jf = pk.Frame(fname, link=pk.Link(fname, offset=mat(pending @ _pose(pos=j.pos))),
                          joint=pk.Joint(j.name, offset=None, joint_type=j.kind, dtype=dt, limits=j.limits,
                                         axis=torch.as_tensor(j.axis, dtype=dt)))
            attach.children = attach.children + [jf]
            attach = jf
            pending = _pose(pos=-j.pos)
        bf = pk.Frame(b.name, link=pk.Link(b.name, offset=mat(pending)),
                      joint=pk.Joint(f"{b.name}::fixed", dtype=dt))
        attach.children = attach.children + [bf]
        frames[i] = bf
    chain = pk.Chain(frames[0], dtype=dt)
    frame_idx = [chain.frame_to_idx[b.name] for b in bodies]
    return chain, frame_idx, list(chain.get_joint_parameter_names())


class _Kinematics:
    """Batched FK over the frames of :func:`_build_chain`, for ``link_transforms``: each frame's local transform is
    ``static @ joint motion`` (pytorch-kinematics' convention), its world transform its parent's times that, and
    everything is kept as (..., B) coordinate planes so that each step is a few element-wise operations over the
    batch (a (B, 4, 4) matmul per frame is dominated by the per-matrix cost of tiny products on a CPU).

    A revolute joint's local rotation ``S_R Rot(a, θ) = S_R + sin θ (S_R K) + (1 - cos θ) (S_R K²)`` (Rodrigues,
    K the axis' cross-product matrix) is one affine combination of three constant matrices for every frame at once;
    a prismatic joint's translation ``S_t + d S_R a``. Frames are composed level by level of the tree. Differentiable
    in q (plain autograd). Checked against pytorch-kinematics' ``Chain`` and MuJoCo's ``mj_kinematics``
    (tests/geometry/test_end_effector.py)."""

    def __init__(self, chain, joint_names: list[str], select: list[int]) -> None:
        F = len(chain.idx_to_frame)
        parents, depth = [-1] * F, [0] * F
        for f in range(F):
            path = chain.parents_indices[f]
            parents[f] = int(path[-2]) if len(path) > 1 else -1
            depth[f] = len(path) - 1
        A = torch.zeros(F, 3, 3, dtype=torch.float64)
        Bk, Ck, D = torch.zeros_like(A), torch.zeros_like(A), torch.zeros(F, 3, dtype=torch.float64)
        St = torch.zeros(F, 3, dtype=torch.float64)
        col = torch.zeros(F, dtype=torch.long)
        kind = torch.zeros(F, dtype=torch.long)  # 0 fixed, 1 revolute, 2 prismatic
        for f in range(F):
            frame = chain.find_frame(chain.idx_to_frame[f])
            S = torch.eye(4, dtype=torch.float64)
            if frame.link.offset is not None:
                S = S @ frame.link.offset.get_matrix()[0].double()
            if frame.joint.offset is not None:
                S = S @ frame.joint.offset.get_matrix()[0].double()
            A[f], St[f] = S[:3, :3], S[:3, 3]
            jt = frame.joint.joint_type
            if jt in ("revolute", "prismatic"):
                a = frame.joint.axis.double().reshape(3)
                a = a / torch.linalg.vector_norm(a)
                col[f] = joint_names.index(frame.joint.name)
                if jt == "revolute":
                    K = torch.tensor([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]], dtype=torch.float64)
                    kind[f], Bk[f], Ck[f] = 1, A[f] @ K, A[f] @ K @ K
                else:
                    kind[f], D[f] = 2, A[f] @ a
        self.F, self.select, self._select_list = F, torch.tensor(select, dtype=torch.long), list(select)
        levels: dict[int, list[int]] = {}
        for f in range(F):
            levels.setdefault(depth[f], []).append(f)
        # per depth: the frames (as an index tensor, for the local transforms) and their parents (python ints)
        self.levels = [(torch.tensor(fs), fs, [parents[f] for f in fs]) for d, fs in sorted(levels.items())]
        # the compiled CPU path's frame order (parents first) and parents
        self.order = torch.tensor([f for _, fs, _ in self.levels for f in fs], dtype=torch.long)
        self.parents = torch.tensor(parents, dtype=torch.long)
        self.A, self.Bk, self.Ck, self.St, self.D = A, Bk, Ck, St, D
        self._masters = {"A": A, "Bk": Bk, "Ck": Ck, "St": St, "D": D}  # float64: every dtype is converted from them
        self.col, self.kind = col, kind

    def to(self, device, dtype) -> _Kinematics:
        new = copy.copy(self)
        for k, v in self._masters.items():
            setattr(new, k, v.to(device=device, dtype=dtype))
        for k in ("col", "kind", "select", "order", "parents"):
            setattr(new, k, getattr(self, k).to(device))
        new.levels = [(f.to(device), fs, ps) for f, fs, ps in self.levels]
        return new

    def compiled(self, dq: torch.Tensor) -> torch.Tensor:
        """(B, J) joint values minus their reference -> (B, len(select), 3, 4) ``[R | t]`` of the selected frames,
        by the compiled CPU kernel (no autograd): the same sums in the same order as :meth:`__call__`, the sines
        and cosines by torch."""
        from gala_exp.geometry._kernels import forward_kinematics

        dq = dq.detach()
        out = torch.empty(dq.shape[0], len(self._select_list), 3, 4, dtype=self.A.dtype)
        forward_kinematics(dq.numpy(), torch.sin(dq).numpy(), (1.0 - torch.cos(dq)).numpy(), self.A.numpy(),
                           self.Bk.numpy(), self.Ck.numpy(), self.St.numpy(), self.D.numpy(), self.col.numpy(),
                           self.kind.numpy(), self.parents.numpy(), self.order.numpy(), self.select.numpy(),
                           out.numpy())
        return out

    def __call__(self, dq: torch.Tensor) -> torch.Tensor:
        """(B, J) joint values minus their reference -> (B, len(select), 4, 4) transforms of the selected frames."""
        B = dq.shape[0]
        # (F, B): each frame's joint value (a fixed frame's is ignored; a tree without joints has none)
        x = dq.T[self.col] if dq.shape[1] else dq.new_zeros(self.F, B)
        rev, pris = (self.kind == 1)[:, None], (self.kind == 2)[:, None]
        s = torch.where(rev, torch.sin(x), torch.zeros_like(x))
        c1 = torch.where(rev, 1.0 - torch.cos(x), torch.zeros_like(x))
        d = torch.where(pris, x, torch.zeros_like(x))
        R_loc = self.A[..., None] + self.Bk[..., None] * s[:, None, None] + self.Ck[..., None] * c1[:, None, None]
        t_loc = self.St[..., None] + self.D[..., None] * d[:, None]  # (F, 3, B)
        Rw: dict[int, tuple[torch.Tensor, torch.Tensor]] = {}  # frame -> world (3, 3, B), (3, B)
        for index, fs, ps in self.levels:
            Rf, tf = R_loc[index], t_loc[index]
            if ps[0] < 0:  # the root level: world = local
                Rl, tl = Rf, tf
            else:
                Rp = torch.stack([Rw[p][0] for p in ps])  # (n, 3, 3, B)
                tp = torch.stack([Rw[p][1] for p in ps])  # (n, 3, B)
                Rl = (Rp[:, :, 0, None] * Rf[:, None, 0] + Rp[:, :, 1, None] * Rf[:, None, 1]
                      + Rp[:, :, 2, None] * Rf[:, None, 2])
                tl = tp + Rp[:, :, 0] * tf[:, None, 0] + Rp[:, :, 1] * tf[:, None, 1] + Rp[:, :, 2] * tf[:, None, 2]
            for i, f in enumerate(fs):
                Rw[f] = (Rl[i], tl[i])
        sel = self._select_list
        R = torch.stack([Rw[f][0] for f in sel])  # (L, 3, 3, B)
        t = torch.stack([Rw[f][1] for f in sel])  # (L, 3, B)
        top = torch.cat([R, t[:, :, None]], dim=2)  # (L, 3, 4, B)
        bottom = torch.zeros(len(sel), 1, 4, B, dtype=top.dtype, device=top.device)
        bottom[:, 0, 3] = 1.0
        return torch.cat([top, bottom], dim=1).permute(3, 0, 1, 2)


# ----------------------------------------------------------------------------------------------------------------
# Banks (eq. 17).


def _largest_remainder(areas: np.ndarray, total: int) -> np.ndarray:
    """Split ``total`` samples over links in proportion to ``areas``, at least one each (Hamilton's method).

    Each link gets max(1, floor(total * a_l / A)); the seats left go to the largest fractional remainders (ties to
    the lower index). If the floors of 1 overshoot, the surplus is taken back from the links whose quota exceeds
    their count by the least, never below 1.
    """
    L = len(areas)
    if total < L:
        raise ValueError(f"bank_size={total} is smaller than the number of links ({L}); each link needs a point")
    quota = total * areas / areas.sum()
    counts = np.maximum(np.floor(quota).astype(np.int64), 1)
    rem = quota - np.floor(quota)
    left = total - int(counts.sum())
    if left > 0:
        for i in sorted(range(L), key=lambda i: (-rem[i], i))[:left]:
            counts[i] += 1
    while left < 0:
        # give back from the most over-served link that can spare one
        cand = [i for i in range(L) if counts[i] > 1]
        i = min(cand, key=lambda i: (quota[i] - counts[i], -i))
        counts[i] -= 1
        left += 1
    return counts


# ----------------------------------------------------------------------------------------------------------------


class EndEffector:
    """An end effector's links, joints and pre-sampled surface banks; batched FK -> point clouds (eq. 17-19).

    Build with :meth:`from_mjcf` or :meth:`from_urdf`. Builds are cached in memory per (source, arguments) — a file
    by its path, modification time and size (not its mesh files': ``clear_cache()`` after editing those), text by
    its hash — so treat instances as read-only. ``to(device, dtype)`` returns a copy on another device or in another
    dtype, like ``Tensor.to``; FK and clouds run where the instance lives (float32 on the CPU by default).

    Attributes:
        source: the path (str) or model text it was built from.
        root_link: name of the root body/link; all transforms and points are in its frame.
        joint_names: (J) movable joints strictly below the root, in document order; the columns of ``q``.
        joint_limits: (J, 2) float tensor [lower, upper]; ±inf for unlimited joints.
        link_names: (L) links that carry the sampled geometry, in depth-first model order.
        link_meshes: (L) ``trimesh.Trimesh`` in link frames (all of a link's geoms of ``mesh_group``, merged, their
            local poses applied). CPU, float64.
        link_areas: (L,) float tensor, surface area of each link mesh (m^2).
        bank_points: (M, 3) float tensor, surface samples in their link's frame, M = bank_size, grouped by link in
            ``link_names`` order.
        bank_links: (M,) int64 tensor indexing ``link_names`` (non-decreasing).
        bank_counts: (L,) int64 tensor, N_l of eq. 17 (proportional to ``link_areas``, sum M, each >= 1).
        n_points, bank_size, mesh_group, seed: the build arguments (``bank_size`` resolved: ``BANK_OVERSAMPLE *
            n_points`` unless given). ``seed`` fixes the bank; the per-frame resample draws from the generator
            passed to :meth:`point_cloud`.
    """

    def __init__(self, *, source, root_link, bodies: list[_Body], link_ids: list[int], joint_names: list[str],
                 n_points: int, bank_size: int, mesh_group: str, seed: int) -> None:
        import trimesh

        self.source = source
        self.root_link = root_link
        self.mesh_group = mesh_group
        self.n_points = int(n_points)
        self.bank_size = int(bank_size)
        self.seed = int(seed)

        chain, frame_idx, pk_order = _build_chain(bodies)
        by_name = {j.name: j for b in bodies for j in b.joints}
        self.joint_names: list[str] = list(joint_names)
        self.link_names: list[str] = [bodies[i].name for i in link_ids]
        self._chain = chain
        self._perm = torch.tensor([self.joint_names.index(n) for n in pk_order], dtype=torch.long)
        self._link_frames = torch.tensor([frame_idx[i] for i in link_ids], dtype=torch.long)
        self._kin = _Kinematics(chain, self.joint_names, [frame_idx[i] for i in link_ids])
        self._ref = torch.tensor([by_name[n].ref for n in self.joint_names], dtype=torch.float64)
        self.joint_limits = torch.tensor([by_name[n].limits for n in self.joint_names],
                                         dtype=torch.float64).reshape(-1, 2)
        self._kinds = [by_name[n].kind for n in self.joint_names]

        self.link_meshes = [trimesh.util.concatenate(bodies[i].geoms) if len(bodies[i].geoms) > 1
                            else bodies[i].geoms[0] for i in link_ids]
        areas = np.array([mesh.area for mesh in self.link_meshes], dtype=np.float64)
        if not np.all(np.isfinite(areas)) or np.any(areas <= 0):
            bad = [n for n, a in zip(self.link_names, areas) if not (a > 0)]
            raise ValueError(f"links with zero or invalid surface area: {bad}")
        self.link_areas = torch.tensor(areas, dtype=torch.float64)
        self._set_bank(self.bank_size, torch.device("cpu"), torch.float64)
        self._rebanked: dict[tuple[int, int], EndEffector] = {}
        self._to(torch.device("cpu"), torch.float32)

    def _set_bank(self, bank_size: int, device: torch.device, dtype: torch.dtype) -> None:
        """Sample the eq. 17 banks: N_l ∝ link area (largest remainder, each >= 1), area-uniform on each link mesh
        (trimesh: faces by area, uniform inside the face), seeded by ``self.seed`` alone, so a bank depends only on
        (model, arguments, bank_size, seed)."""
        counts = _largest_remainder(self.link_areas.double().cpu().numpy(), bank_size)
        rng = np.random.default_rng(self.seed)
        pts = [_sample_link(mesh, int(c), rng) for mesh, c in zip(self.link_meshes, counts)]
        self.bank_size = int(bank_size)
        self.bank_counts = torch.tensor(counts, dtype=torch.long, device=device)
        self.bank_points = torch.tensor(np.concatenate(pts, axis=0), dtype=dtype, device=device)
        self.bank_links = torch.repeat_interleave(torch.arange(len(counts), device=device), self.bank_counts)
        self._bank_split = [int(c) for c in counts]

    # ------------------------------------------------------------------------------------------------------------
    # constructors

    @classmethod
    def from_mjcf(cls, source, *, root: str | None = None, links: Sequence[str] | None = None,
                  mesh_group: str = "collision", n_points: int = 1024, bank_size: int | None = None,
                  seed: int = 0, base_dir: str | os.PathLike | None = None) -> "EndEffector":
        """Build from an MJCF file path or MJCF text (e.g. robosuite's ``GripperModel().get_xml()``).

        Args:
            source: path to an MJCF file, or its text. Mesh files of a file resolve relative to it (honouring
                ``<compiler meshdir/assetdir>``); text needs absolute paths, or ``base_dir``.
            root: root body name; default the first body below the world.
            links: bodies whose geometry forms the cloud; default every body under (and including) the root that
                has a geom of ``mesh_group``.
            mesh_group: ``"collision"`` or ``"visual"`` (see the module docstring for the MJCF rule).
            n_points: N, points per cloud.
            bank_size: M, pre-sampled bank points (default ``BANK_OVERSAMPLE * n_points``: every cloud is a fresh
                subset, App. A-b's resample); ``bank_size == n_points`` is the deterministic special case.
            seed: seeds the bank sampling (the per-frame resample draws from ``point_cloud``'s generator).
            base_dir: directory that relative asset paths in ``source`` text resolve against (also overrides the
                file's own directory for a path).
        """
        return cls._build("mjcf", source, root=root, links=links, mesh_group=mesh_group, n_points=n_points,
                          bank_size=bank_size, seed=seed, base_dir=base_dir)

    @classmethod
    def from_urdf(cls, source, *, root: str | None = None, links: Sequence[str] | None = None,
                  mesh_group: str = "collision", n_points: int = 1024, bank_size: int | None = None,
                  seed: int = 0, base_dir: str | os.PathLike | None = None) -> "EndEffector":
        """Build from a URDF file path or URDF text; arguments as :meth:`from_mjcf`.

        ``root`` defaults to the URDF's root link (the one link that is no joint's child). Mesh filenames resolve
        relative to the URDF's directory; ``package://pkg/rel`` is looked up as ``pkg/rel`` or ``rel`` in that
        directory and its ancestors. ``joint_names`` follow the order of the ``<joint>`` elements in the file.
        """
        return cls._build("urdf", source, root=root, links=links, mesh_group=mesh_group, n_points=n_points,
                          bank_size=bank_size, seed=seed, base_dir=base_dir)

    @classmethod
    def _build(cls, fmt, source, *, root, links, mesh_group, n_points, bank_size, seed, base_dir):
        _check_mesh_group(mesh_group)
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
            raise ValueError(f"n_points must be a positive int, got {n_points!r}")
        bank_size = BANK_OVERSAMPLE * n_points if bank_size is None else bank_size
        if isinstance(bank_size, bool) or not isinstance(bank_size, int) or bank_size < 1:
            raise ValueError(f"bank_size must be a positive int, got {bank_size!r}")
        if isinstance(links, str):
            raise TypeError("links must be a sequence of link names, not a single string")
        text, base, ident = _read_source(source, base_dir)
        key = (fmt, ident, root, None if links is None else tuple(links), mesh_group, n_points, bank_size, int(seed))
        if key in _CACHE:
            return _CACHE[key]

        bodies, joint_names = (_mjcf_tree if fmt == "mjcf" else _urdf_tree)(text, base, root, mesh_group)
        names = [b.name for b in bodies]
        if links is None:
            link_ids = [i for i, b in enumerate(bodies) if b.geoms]
            if not link_ids:
                raise ValueError(f"no body under root {names[0]!r} has {mesh_group} geometry; "
                                 f"geoms per group: {_group_summary(bodies)}")
        else:
            missing = [n for n in links if n not in names]
            if missing:
                raise KeyError(f"links {missing} are not bodies under root {names[0]!r}; available: {names}")
            if len(set(links)) != len(links):
                raise ValueError(f"links has duplicates: {list(links)}")
            empty = [n for n in links if not bodies[names.index(n)].geoms]
            if empty:
                raise ValueError(f"links {empty} have no {mesh_group} geometry; links with some: "
                                 f"{[b.name for b in bodies if b.geoms]}")
            link_ids = [names.index(n) for n in links]
        ee = cls(source=source if isinstance(source, str) else str(source), root_link=names[0], bodies=bodies,
                 link_ids=link_ids, joint_names=joint_names, n_points=n_points, bank_size=bank_size,
                 mesh_group=mesh_group, seed=seed)
        _CACHE[key] = ee
        return ee

    # ------------------------------------------------------------------------------------------------------------
    # device / dtype

    def _to(self, device: torch.device, dtype: torch.dtype) -> None:
        self._chain = self._chain.to(dtype=dtype, device=device)
        self._kin = self._kin.to(device, dtype)
        self._perm = self._perm.to(device)
        self._link_frames = self._link_frames.to(device)
        self._ref = self._ref.to(device=device, dtype=dtype)
        self.joint_limits = self.joint_limits.to(device=device, dtype=dtype)
        self.link_areas = self.link_areas.to(device=device, dtype=dtype)
        self.bank_points = self.bank_points.to(device=device, dtype=dtype)
        self.bank_links = self.bank_links.to(device)
        self.bank_counts = self.bank_counts.to(device)

    def to(self, device=None, dtype: torch.dtype | None = None) -> "EndEffector":
        """A copy on ``device`` with floating tensors in ``dtype`` (self if nothing changes). Meshes stay on the CPU."""
        device = self.device if device is None else torch.device(device)
        dtype = self.dtype if dtype is None else dtype
        if not dtype.is_floating_point:
            raise ValueError(f"dtype must be floating point, got {dtype}")
        if device == self.device and dtype == self.dtype:
            return self
        new = copy.copy(self)
        new._chain = copy.deepcopy(self._chain)  # Chain.to works in place
        new._rebanked = {}
        new._to(device, dtype)
        return new

    def with_bank(self, n_points: int, bank_size: int | None = None) -> EndEffector:
        """This end effector with ``n_points`` per cloud and a bank of ``bank_size`` points (default
        ``BANK_OVERSAMPLE * n_points``), on the same device and dtype; self if both already match.

        The kinematics and meshes are shared; the bank is sampled anew exactly as a build with these arguments and
        the same seed would sample it (so ``from_mjcf(..., n_points=N, bank_size=M).bank_points`` equals
        ``from_mjcf(...).with_bank(N, M).bank_points``). Copies are cached per (n_points, bank_size).
        """
        if isinstance(n_points, bool) or not isinstance(n_points, int) or n_points < 1:
            raise ValueError(f"n_points must be a positive int, got {n_points!r}")
        bank_size = BANK_OVERSAMPLE * n_points if bank_size is None else bank_size
        if isinstance(bank_size, bool) or not isinstance(bank_size, int) or bank_size < 1:
            raise ValueError(f"bank_size must be a positive int, got {bank_size!r}")
        if (n_points, bank_size) == (self.n_points, self.bank_size):
            return self
        key = (n_points, bank_size)
        if key not in self._rebanked:
            new = copy.copy(self)  # shares the chain (already on this device and dtype) and the meshes
            new.n_points = n_points
            new._rebanked = {}
            if bank_size != self.bank_size:
                new._set_bank(bank_size, self.device, self.dtype)
            self._rebanked[key] = new
        return self._rebanked[key]

    @property
    def device(self) -> torch.device:
        return self.bank_points.device

    @property
    def dtype(self) -> torch.dtype:
        return self.bank_points.dtype

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_links(self) -> int:
        return len(self.link_names)

    @property
    def joint_kinds(self) -> list[str]:
        """``"revolute"`` (MuJoCo hinge, URDF revolute/continuous: the coordinate is an angle, rad) or ``"prismatic"``
        (MuJoCo slide, URDF prismatic: a position, m) for each joint, in ``joint_names`` order."""
        return list(self._kinds)

    def __repr__(self) -> str:
        return (f"EndEffector(root={self.root_link!r}, joints={self.num_joints}, links={self.num_links}, "
                f"bank={self.bank_size}, n_points={self.n_points}, mesh_group={self.mesh_group!r}, "
                f"device={self.device}, dtype={self.dtype})")

    # ------------------------------------------------------------------------------------------------------------
    # kinematics and clouds

    def _check_q(self, q) -> torch.Tensor:
        if not isinstance(q, torch.Tensor):
            raise TypeError(f"q must be a torch.Tensor of shape (B, {self.num_joints}), got {type(q).__name__}")
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise ValueError(f"q must have shape (B, J) with J={self.num_joints} joints in the order "
                             f"{self.joint_names}; got {tuple(q.shape)}")
        if not q.is_floating_point():
            raise ValueError(f"q must be floating point, got {q.dtype}")
        if not bool(torch.isfinite(q).all()):
            raise ValueError("q has non-finite entries")
        return q.to(device=self.device, dtype=self.dtype)

    def link_transforms(self, q: torch.Tensor) -> torch.Tensor:
        """Pose of every link frame in the root frame.

        Args:
            q: (B, J) float, joint positions in ``joint_names`` order (rad, m).

        Returns:
            (B, L, 4, 4) homogeneous transforms, ``p_root = T[b, l] @ [p_link, 1]``, in ``self.dtype`` on
            ``self.device``; differentiable in ``q``. On the CPU, for a ``q`` without a graph, by the compiled
            kernel (the torch path's sums in its order).
        """
        dq = self._check_q(q) - self._ref
        if self.device.type != "cpu" or (torch.is_grad_enabled() and dq.requires_grad):
            return self._kin(dq)
        T = torch.empty(dq.shape[0], self.num_links, 4, 4, dtype=self.dtype)
        T[:, :, :3] = self._kin.compiled(dq)
        T[:, :, 3] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=self.dtype)
        return T

    def _link_transforms_pk(self, q: torch.Tensor) -> torch.Tensor:
        """``link_transforms`` by pytorch-kinematics' ``Chain`` (the reference the tests hold the fast FK to)."""
        th = (self._check_q(q) - self._ref)[:, self._perm]  # pytorch-kinematics' own joint order
        T = self._chain.forward_kinematics_tensor(th)  # (frames, B, 4, 4)
        return T[self._link_frames].transpose(0, 1)

    def posed_bank(self, q: torch.Tensor, transforms: torch.Tensor | None = None) -> torch.Tensor:
        """Eq. 18-19 before the resample: every bank point moved by FK, the union over links in bank order.

        Args:
            q: (B, J) float, joint positions in ``joint_names`` order.
            transforms: ``link_transforms(q)`` when the caller has it already (one FK for clouds and keypoints).

        Returns:
            (B, bank_size, 3) root-frame points in ``self.dtype``; point i belongs to link ``bank_links[i]``.
        """
        T = self.link_transforms(q) if transforms is None else transforms
        Rt, t = T[..., :3, :3].transpose(-1, -2), T[..., :3, 3]
        # The bank is grouped by link, so each link is one (N_l, 3) @ (B, 3, 3) product: ~10x faster on a CPU than
        # gathering a 4x4 transform per point, and no (B, M, 4, 4) intermediate.
        parts = self.bank_points.split(self._bank_split)
        return torch.cat([parts[l] @ Rt[:, l] + t[:, l, None] for l in range(self.num_links)], dim=1)

    def point_cloud(self, q: torch.Tensor, generator: torch.Generator | None = None, *,
                    return_links: bool = False, transforms: torch.Tensor | None = None,
                    draw: str = "uniform") -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
        """Eq. 18-19: move the banks by FK and resample the union to ``n_points`` (App. A-b).

        Every cloud (row of ``q``) is its own subset of ``n_points`` of the ``bank_size`` bank points, drawn on
        ``self.device``, so two frames with the same joints show different points of the same area-uniform
        distribution (module docstring), as human clouds resampled from their mesh do.

        Args:
            q: (B, J) float, joint positions in ``joint_names`` order.
            generator: a ``torch.Generator`` on ``self.device`` that drives the resample (a seed fixes the clouds;
                None: torch's global generator). Unused when ``bank_size == n_points``: the cloud is then the whole
                posed bank, deterministic and bank-ordered.
            return_links: also return the link (index into ``link_names``) of every point.
            transforms: ``link_transforms(q)`` when the caller has it already (as :meth:`posed_bank`).
            draw: ``"uniform"`` (a uniform subset without replacement of the posed bank, in the order of a top-k
                of M uniform keys: the stream the published zoo entries were trained and measured with) or
                ``"stratified"`` (one point of each stratum of ``bank_size / n_points`` consecutive bank points,
                only the N drawn posed: the same inclusion probability per bank point, ~30x faster; needs
                ``bank_size`` a multiple of ``n_points``) — module docstring, "The per-frame draw".

        Returns:
            (B, n_points, 3) root-frame points in ``self.dtype``, differentiable in ``q``; with ``return_links`` also
            (B, n_points) int64 link ids. A stratified cloud is in stratum order (grouped by link).
        """
        from gala_exp.geometry.mesh_sampling import resample

        if draw not in DRAWS:
            raise ValueError(f"draw must be one of {DRAWS}, got {draw!r}")
        if self.bank_size == self.n_points:
            pts = self.posed_bank(q, transforms)
            if return_links:
                return pts, self.bank_links.expand(pts.shape[0], -1)
            return pts
        grad = torch.is_grad_enabled() and (q.requires_grad if transforms is None else transforms.requires_grad)
        compiled = self.device.type == "cpu" and not grad
        if transforms is not None:
            T = transforms
        elif compiled:  # (B, L, 3, 4): the kernels read [R | t] only
            T = self._kin.compiled(self._check_q(q) - self._ref)
        else:
            T = self._kin(self._check_q(q) - self._ref)
        if draw == "uniform":
            if compiled:  # the same keys and top-k (the zoo stream), then only the N kept points posed
                keys = torch.rand(T.shape[0], self.bank_size, generator=generator, device=self.device)
                idx = keys.topk(self.n_points, dim=-1, largest=False, sorted=True).indices
                out = self._pose_compiled(T, idx)
            else:
                pts = self.posed_bank(q, T)
                out, idx = resample(pts, self.n_points, method="random", generator=generator, return_indices=True)
        else:
            words, bits = self._stratified_words(T.shape[0], generator)
            if compiled:  # one pass: fields -> bank index -> posed point, frame by frame in the caches
                from gala_exp.geometry._kernels import pose_drawn

                k = self.bank_size // self.n_points
                out = torch.empty(T.shape[0], self.n_points, 3, dtype=self.dtype)
                idx = torch.empty(T.shape[0] if return_links else 0, self.n_points if return_links else 0,
                                  dtype=torch.long)
                pose_drawn(words.numpy(), bits, k, self.bank_points.numpy(), self.bank_links.numpy(),
                           T.detach().numpy(), out.numpy(), idx.numpy())
            else:
                idx = self._stratified_from_words(words, bits)
                out = self.pose_bank_points(T, idx)
        if return_links:
            return out, self.bank_links[idx]
        return out

    def _pose_compiled(self, T: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """(B, n, 3) bank points ``idx`` (B, n) posed by their links' transforms, by the compiled CPU kernel."""
        from gala_exp.geometry._kernels import pose_indices

        out = torch.empty(*idx.shape, 3, dtype=self.dtype)
        pose_indices(idx.numpy(), self.bank_points.numpy(), self.bank_links.numpy(), T.detach().numpy(), out.numpy())
        return out

    def stratified_indices(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """(batch, N) int64 bank indices: for each cloud and stratum s (bank points k s .. k s + k - 1, k =
        bank_size / n_points), one drawn uniformly and independently. Every bank point is in a cloud with
        probability exactly 1/k, as in a uniform subset; two points of one stratum never are together."""
        return self._stratified_from_words(*self._stratified_words(batch, generator))

    def _stratified_words(self, batch: int, generator: torch.Generator | None) -> tuple[torch.Tensor, int]:
        """The stratified draw's random numbers: (words, bits). k = bank_size / n_points a power of two: (batch,
        ceil(n / per)) 32-bit words in int64, each ``per = 32 // bits`` fields of ``bits = log2 k`` bits (two random
        bits per point at k = 4); otherwise bits 0 and (batch, n) offsets in [0, k). k = 1 draws nothing."""
        if self.bank_size % self.n_points:
            raise ValueError(f"bank_size {self.bank_size} is not a multiple of n_points {self.n_points}")
        k, n = self.bank_size // self.n_points, self.n_points
        if k == 1:  # the whole bank
            return torch.zeros(batch, n, dtype=torch.long, device=self.device), 0
        if k & (k - 1) == 0 and k <= 2 ** 16:  # a power of two: b-bit fields of 32-bit draws, 32 / b per draw
            bits = k.bit_length() - 1
            words = torch.randint(0, 2 ** 32, (batch, -(-n // (32 // bits))), generator=generator,
                                  device=self.device, dtype=torch.int64)
            return words, bits
        return torch.randint(0, k, (batch, n), generator=generator, device=self.device), 0

    def _stratified_from_words(self, words: torch.Tensor, bits: int) -> torch.Tensor:
        """(batch, n) bank indices of :meth:`_stratified_words`' draw: stratum s takes field s % per of word
        s // per (low bits first), or offset s, at k s + offset."""
        k, n = self.bank_size // self.n_points, self.n_points
        base = torch.arange(0, self.bank_size, k, device=words.device)
        if bits == 0:
            return base + words
        per = 32 // bits
        shifts = torch.arange(0, per * bits, bits, device=words.device)
        r = ((words[..., None] >> shifts) & (k - 1)).reshape(words.shape[0], -1)[:, :n]
        return base + r

    def pose_bank_points(self, transforms: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """Eq. 18 for chosen bank points only: (B, n, 3) root-frame positions of bank points ``idx`` (B, n) under
        ``transforms`` (B, L, 4, 4). The columns of ``idx`` must keep to the stratum layout of
        :meth:`stratified_indices` (column s within stratum s): the columns of the strata inside link l are posed
        with link l's transform, coordinate by coordinate over (B, n_l) planes (x_j = sum_c R_jc p_c + t_j: a
        (B, n_l, 3) @ (B, 3, 3) bmm is ~2x slower on a CPU, its matrices are too small); the few strata across a
        link boundary with their own points' links, gathered."""
        plan = self._stratum_plan()
        B, n = idx.shape
        R, t = transforms[..., :3, :3], transforms[..., :3, 3]
        bank_t = self._bank_points_t()  # (3, M)
        P = torch.index_select(bank_t, 1, idx.reshape(-1)).view(3, B, n)  # coordinate planes of the drawn points
        grad = torch.is_grad_enabled() and transforms.requires_grad
        out = None if grad else torch.empty(3, B, n, dtype=P.dtype, device=P.device)
        planes = []
        for kind, a, b, link in plan:
            if kind == "link":
                Rl, tl, p = R[:, link], t[:, link], P[:, :, a:b]
                if grad:  # out of place, for autograd
                    planes.append(torch.stack([p[0] * Rl[:, j, 0:1] + p[1] * Rl[:, j, 1:2] + p[2] * Rl[:, j, 2:3]
                                               + tl[:, j:j + 1] for j in range(3)]))
                    continue
                for j in range(3):  # in place into the output planes: no temporaries of (B, n_l)
                    o = out[j, :, a:b]
                    torch.mul(p[0], Rl[:, j, 0:1], out=o)
                    o.addcmul_(p[1], Rl[:, j, 1:2]).addcmul_(p[2], Rl[:, j, 2:3]).add_(tl[:, j:j + 1])
            else:  # strata across a link boundary: each point's own link
                lk = self.bank_links[idx[:, a:b]]  # (B, m)
                rows = torch.arange(B, device=idx.device)[:, None]
                x = (R[rows, lk] @ P[:, :, a:b].permute(1, 2, 0)[..., None]).squeeze(-1) + t[rows, lk]
                if grad:
                    planes.append(x.permute(2, 0, 1))
                else:
                    out[:, :, a:b] = x.permute(2, 0, 1)
        if grad:
            out = torch.cat(planes, dim=2) if len(planes) > 1 else planes[0]
        return out.permute(1, 2, 0).contiguous()

    def _bank_points_t(self) -> torch.Tensor:
        """(3, M) the bank's coordinates as rows (cached per bank tensor: ``to`` and ``with_bank`` make new ones)."""
        cached = getattr(self, "_bank_t_cache", None)
        if cached is None or cached[0] is not self.bank_points:
            cached = (self.bank_points, self.bank_points.t().contiguous())
            self._bank_t_cache = cached
        return cached[1]

    def _stratum_plan(self) -> list[tuple[str, int, int, int]]:
        """Runs of strata (columns a..b of a stratified draw): ("link", a, b, l) for strata inside link l,
        ("mixed", a, b, -1) for strata across a link boundary. Cached per (n_points, bank_size)."""
        key = (self.n_points, self.bank_size)
        cached = getattr(self, "_plan_cache", None)
        if cached is not None and cached[0] == key:
            return cached[1]
        k = self.bank_size // self.n_points
        links = self.bank_links.cpu().numpy()
        first, last = links[0::k], links[k - 1::k]
        label = np.where(first == last, first, -1)
        plan, a = [], 0
        for s in range(1, len(label) + 1):
            if s == len(label) or label[s] != label[a]:
                plan.append(("link" if label[a] >= 0 else "mixed", a, s, int(label[a])))
                a = s
        self._plan_cache = (key, plan)
        return plan


def _sample_link(mesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` area-uniform points on a trimesh (faces by area, uniform inside the face), drawn from ``rng``."""
    import trimesh

    return trimesh.sample.sample_surface(mesh, int(count), seed=rng)[0]


def _group_summary(bodies: list[_Body]) -> dict:
    out: dict[str, int] = {}
    for b in bodies:
        for k, v in b.all_group_counts.items():
            if k in MESH_GROUPS:
                out[k] = out.get(k, 0) + v
    return out
