"""The embodiment registry: which model stands behind each dataset's state, and how state becomes joints.

App. A-b: "embodiment-specific processing is restricted to converting the recorded state into the joint
configuration required for forward kinematics". An :class:`Embodiment` is that conversion (``state_to_joints``)
plus the per-hand :class:`~gala_exp.geometry.end_effector.EndEffector` models and the fixed rotation from each
model's root frame into the canonical hand frame of docs/design.md §3; everything downstream is shared.

::

    state (B, S) ──state_to_joints──> {side: q (B, J)} ──EndEffector.point_cloud──> root-frame (B, N, 3)
                                                       ──canonical_rotation[side]──> canonical (B, N, 3), metres

Canonical frame (docs/design.md §3, eq. 16 as written, no mirroring): fingers point along +y, the thumb side is +x on
both sides, the palm faces +z on a right hand and -z on a left hand. Dexterous hands get there by applying eq. 16 itself
to the model at its open pose, computed once when the model is built (:func:`hand_rotation`: wrist = root origin, MCPs =
the joint origins of the proximal finger links), so they match the human hand of the same side by construction. Grippers
carry a hard-coded constant (the approach direction on +y, the jaw axis on x with robosuite's "left" jaw — the finger
its dexterous hands call the thumb — on +x), checked against the geometry by
:func:`gripper_rotation` in the tests. ``tests/embodiments/test_alignment.py`` compares every robot hand with the
procedural human hand of the same side.

Everything embodiment-specific lives on its :class:`Embodiment` (declared by its module beside this one): the state
-> joints and state -> native maps, the units of each native dimension (``native_units``), the 11 keypoint slots of
each hand (``keypoint_spec``, see :mod:`gala_exp.embodiments.keypoints`) and, for full-pose layouts, the wrist pose
(``wrist_pose``). Data and models ask the registry; they never branch on an embodiment's name.

The embodiment id vocabulary is the registration order (:func:`vocabulary`): the shipped entries first, in
``_BUILTIN_MODULES`` order, then whatever is registered. The data configs read it through the OmegaConf resolver
``${gala:embodiments}`` / ``${gala:num_embodiments}`` (:func:`register_config_resolver`, run on import of
:mod:`gala_exp.embodiments`).

Public API: :func:`get`, :func:`names`, :func:`vocabulary`, :func:`register`, :func:`unregister`; shipped entries
live one module per family beside this one and are loaded on first use.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import torch

from gala_exp.batch import SIDES
from gala_exp.embodiments.keypoints import Slot, check_slots
from gala_exp.geometry.end_effector import EndEffector

__all__ = [
    "JOINT_KIND_UNITS",
    "KINDS",
    "NATIVE_UNITS",
    "SIDES",
    "Embodiment",
    "get",
    "gripper_rotation",
    "hand_rotation",
    "names",
    "register",
    "register_config_resolver",
    "robosuite_gripper_file",
    "robosuite_gripper_text",
    "rotation_from_axes",
    "unregister",
    "vocabulary",
]

KINDS: tuple[str, ...] = ("human", "gripper", "dexterous")
#: Units a native dimension may have: "rad" (a revolute joint's angle), "m" (a prismatic joint's position) or
#: "opening" (a normalised gripper command in [0, 1], dimensionless: Robotiq's position, 0 open, 1 closed). Metrics
#: over native dimensions must not average across units.
NATIVE_UNITS: tuple[str, ...] = ("rad", "m", "opening")
#: The unit of a model joint's coordinate, by ``EndEffector.joint_kinds`` (MuJoCo hinge/slide, URDF joint types).
JOINT_KIND_UNITS: dict[str, str] = {"revolute": "rad", "prismatic": "m"}

JointsFn = Callable[[torch.Tensor], dict]
WristPoseFn = Callable[[torch.Tensor], dict]
KeypointsFn = Callable[[str, Sequence[str]], Sequence[Slot]]


@dataclass(eq=False)
class Embodiment:
    """One embodiment: its hands' models, their canonical rotations, and the state -> joints map.

    Attributes:
        name: registry key.
        kind: ``"human"``, ``"gripper"`` or ``"dexterous"``.
        sides: hands it can have, e.g. ``("right",)`` for a single gripper, ``("left", "right")`` for GR-1.
        state_dims: the state widths S it accepts (``state_to_joints`` raises on any other).
        native_dim: J_native, the width of each hand's embodiment-native joint vector (``native``).
        state_layout: a human-readable description of the state layout(s).
        models: side -> where the model comes from (for provenance and error messages).
        joints_fn: ``(B, S) -> {side: (B, J)}`` on a validated state; J follows ``end_effectors[side].joint_names``.
        native_fn: ``(B, S) -> {side: (B, native_dim)}``.
        end_effector_fn: ``side -> EndEffector`` (called lazily, once per side).
        rotation_fn: ``(side, EndEffector) -> (3, 3)`` rotation from the root frame to the canonical frame
            (called once, when ``canonical_rotation`` is first read).
        native_units: ``native_dim`` entries of :data:`NATIVE_UNITS`, the unit of each native dimension.
        keypoints_fn: ``(side, link_names) -> 11 slots`` (:mod:`gala_exp.embodiments.keypoints`), or None for an
            embodiment without robot keypoints (humans take theirs from the hand sidecar).
        wrist_pose_fn: ``(B, S) -> {side: (R (B, 3, 3), p (B, 3))}`` on a validated state whose width is in
            ``wrist_pose_dims``: the wrist pose a full-pose layout records.
        wrist_pose_dims: the state widths that record the wrist pose (a subset of ``state_dims``).
        arm_fn: ``side -> WristChain`` (:mod:`gala_exp.embodiments.arms`), the FK of the arm carrying the hand
            from its base to the hand's root frame (called lazily, once per side), or None.
        arm_joints_fn: ``(B, S) -> {side: (B, J_arm)}`` on a validated state whose width is in ``arm_dims``, the
            arm joints in the chain's ``joint_names`` order.
        arm_dims: the state widths that record the arm joints (a subset of ``state_dims``).
    """

    name: str
    kind: str
    sides: tuple[str, ...]
    state_dims: tuple[int, ...]
    native_dim: int
    state_layout: str
    models: dict[str, str] = field(default_factory=dict)
    joints_fn: JointsFn | None = None
    native_fn: JointsFn | None = None
    end_effector_fn: Callable[[str], EndEffector] | None = None
    rotation_fn: Callable[[str, EndEffector], torch.Tensor] | None = None
    native_units: tuple[str, ...] = ()
    keypoints_fn: KeypointsFn | None = None
    wrist_pose_fn: WristPoseFn | None = None
    wrist_pose_dims: tuple[int, ...] = ()
    arm_fn: Callable[[str], object] | None = None
    arm_joints_fn: JointsFn | None = None
    arm_dims: tuple[int, ...] = ()
    _arm: dict = field(default_factory=dict, init=False, repr=False)
    _ee: dict | None = field(default=None, init=False, repr=False)
    _rot: dict | None = field(default=None, init=False, repr=False)
    _ee_on: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"embodiment {self.name!r}: kind must be one of {KINDS}, got {self.kind!r}")
        bad = [s for s in self.sides if s not in SIDES]
        if bad or not self.sides:
            raise ValueError(f"embodiment {self.name!r}: sides must be a non-empty subset of {SIDES}, got "
                             f"{self.sides!r}")
        units = tuple(self.native_units)
        if len(units) != self.native_dim or any(u not in NATIVE_UNITS for u in units):
            raise ValueError(f"embodiment {self.name!r}: native_units must give one of {NATIVE_UNITS} for each of "
                             f"its {self.native_dim} native dims, got {units!r}")
        self.native_units = units
        extra = [d for d in self.wrist_pose_dims if d not in self.state_dims]
        if extra or (self.wrist_pose_dims and self.wrist_pose_fn is None):
            raise ValueError(f"embodiment {self.name!r}: wrist_pose_dims {self.wrist_pose_dims} need a wrist_pose_fn "
                             f"and must be among state_dims {self.state_dims}")
        extra = [d for d in self.arm_dims if d not in self.state_dims]
        if extra or (self.arm_dims and (self.arm_fn is None or self.arm_joints_fn is None)):
            raise ValueError(f"embodiment {self.name!r}: arm_dims {self.arm_dims} need an arm_fn and an "
                             f"arm_joints_fn and must be among state_dims {self.state_dims}")

    # ------------------------------------------------------------------------------------------------------------

    @property
    def end_effectors(self) -> dict[str, EndEffector]:
        """side -> EndEffector on the CPU, built on first access (banks cached per model and arguments): N = 1024
        points per cloud from a bank of ``BANK_OVERSAMPLE`` x N (``EndEffector.with_bank`` for other sizes)."""
        if self.end_effector_fn is None:
            return {}
        return {side: self.end_effector(side) for side in self.sides}

    def end_effector(self, side: str, device=None) -> EndEffector:
        """The ``side`` end effector on ``device`` (default CPU), built on first use; copies cached per device."""
        if self.end_effector_fn is None or side not in self.sides:
            raise KeyError(f"embodiment {self.name!r} has no {side!r} end effector; it has "
                           f"{list(self.sides) if self.end_effector_fn else []}")
        if self._ee is None:
            self._ee = {}
        if side not in self._ee:
            self._ee[side] = self.end_effector_fn(side)
        device = torch.device("cpu") if device is None else torch.device(device)
        key = (side, device)
        if key not in self._ee_on:
            self._ee_on[key] = self._ee[side].to(device)
        return self._ee_on[key]

    def rotation(self, side: str) -> torch.Tensor:
        """(3, 3) float32 CPU rotation from the ``side`` model's root frame to the canonical frame: ``c = R @ p``."""
        if self._rot is None:
            self._rot = {}
        if side not in self._rot:
            if self.rotation_fn is None:
                raise KeyError(f"embodiment {self.name!r} has no canonical rotation (no end effectors)")
            self._rot[side] = self.rotation_fn(side, self.end_effector(side)).to(torch.float32).cpu()
        return self._rot[side]

    @property
    def canonical_rotation(self) -> dict[str, torch.Tensor]:
        """side -> (3, 3) float32 rotation taking root-frame vectors to canonical ones: ``c = R @ p``."""
        if self.rotation_fn is None:
            return {}
        return {side: self.rotation(side) for side in self.sides}

    # ------------------------------------------------------------------------------------------------------------

    def _check_state(self, state) -> torch.Tensor:
        if not isinstance(state, torch.Tensor):
            raise TypeError(f"{self.name}: state must be a torch.Tensor of shape (B, S), got {type(state).__name__}")
        if state.ndim != 2 or state.shape[1] not in self.state_dims:
            raise ValueError(f"{self.name}: state must have shape (B, S) with S in {list(self.state_dims)}; got "
                             f"{tuple(state.shape)}. Layout: {self.state_layout}")
        if not state.is_floating_point():
            raise ValueError(f"{self.name}: state must be floating point, got {state.dtype}")
        return state

    def state_to_joints(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        """state (B, S) -> {side: q (B, J)} in each end effector's ``joint_names`` order (see ``state_layout``)."""
        if self.joints_fn is None:
            raise ValueError(f"{self.name}: this embodiment has no joint state")
        return self.joints_fn(self._check_state(state))

    def native(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        """state (B, S) -> {side: (B, native_dim)}, the embodiment-native joint vector of each hand present."""
        if self.native_fn is None:
            raise ValueError(f"{self.name}: this embodiment has no native joint vector")
        return self.native_fn(self._check_state(state))

    def has_wrist_pose(self, state_dim: int) -> bool:
        """Whether a ``state_dim``-wide state records the wrist pose (a full-pose layout)."""
        return int(state_dim) in self.wrist_pose_dims

    def wrist_pose(self, state: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """state (B, S) -> {side: (R (B, 3, 3), p (B, 3))}, the wrist pose of each hand a full-pose state records."""
        state = self._check_state(state)
        if not self.has_wrist_pose(state.shape[1]):
            raise ValueError(f"{self.name}: a {state.shape[1]}-d state records no wrist pose; full-pose widths: "
                             f"{list(self.wrist_pose_dims)}. Layout: {self.state_layout}")
        return self.wrist_pose_fn(state)

    def has_arm(self, state_dim: int) -> bool:
        """Whether a ``state_dim``-wide state records the joints of an arm whose model gives the wrist pose by FK."""
        return int(state_dim) in self.arm_dims

    def arm_chain(self, side: str):
        """The ``side`` arm's :class:`~gala_exp.embodiments.arms.WristChain`, built on first use."""
        if self.arm_fn is None or side not in self.sides:
            raise KeyError(f"embodiment {self.name!r} has no {side!r} arm model")
        if side not in self._arm:
            self._arm[side] = self.arm_fn(side)
        return self._arm[side]

    def arm_joints(self, state: torch.Tensor) -> dict[str, torch.Tensor]:
        """state (B, S) -> {side: (B, J_arm)}: the arm joints the state records, in the side's chain's
        ``joint_names`` order (a slice of the state: no FK). What the data workers ship for the on-device FK."""
        state = self._check_state(state)
        if not self.has_arm(state.shape[1]):
            raise ValueError(f"{self.name}: a {state.shape[1]}-d state records no arm joints with an arm model; "
                             f"arm widths: {list(self.arm_dims)}. Layout: {self.state_layout}")
        return self.arm_joints_fn(state)

    def arm_wrist_pose(self, state: torch.Tensor) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """state (B, S) -> {side: (R (B, 3, 3), p (B, 3))}: each hand's root frame in its arm's base frame, by FK of
        the arm joints the state records (state's dtype and device). The data pipeline does not call it: it runs the
        chains on the collated ``arm_joints`` of a whole batch on the device (``data.clouds``)."""
        out = {}
        for side, q in self.arm_joints(state).items():
            T = self.arm_chain(side)(q).to(state.dtype)
            out[side] = (T[:, :3, :3], T[:, :3, 3])
        return out

    def wrist_pose_source(self, state_dim: int | None) -> str | None:
        """Where a hand's wrist pose comes from for a ``state_dim``-wide state: ``"state"`` (a full-pose layout),
        ``"arm"`` (FK of the arm joints), ``"keypoints"`` (humans: the palm frame of the sidecar's keypoints) or
        None (unknown: the hand-motion variant masks what depends on it)."""
        if self.kind == "human":
            return "keypoints"
        if state_dim is not None and self.has_wrist_pose(state_dim):
            return "state"
        if state_dim is not None and self.has_arm(state_dim):
            return "arm"
        return None

    def keypoint_spec(self, side: str, link_names: Sequence[str] | None = None) -> list[Slot]:
        """The 11 keypoint slots of the ``side`` hand (:mod:`gala_exp.embodiments.keypoints`), checked against
        ``link_names`` (default: the ``side`` end effector's, which builds it)."""
        if self.keypoints_fn is None or side not in self.sides:
            raise KeyError(f"embodiment {self.name!r} has no robot keypoints for side {side!r}; declare keypoints_fn "
                           f"in its module (sides {list(self.sides)})")
        if link_names is None:
            link_names = self.end_effector(side).link_names
        return check_slots(f"{self.name} ({side})", self.keypoints_fn(side, link_names), link_names)

    def point_cloud(self, state: torch.Tensor, generator: torch.Generator | None = None, *,
                    convention: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Eq. 17-19 for every hand present in ``state``, in the canonical frame (metres).

        Args:
            state: (B, S) float, see ``state_layout``. The clouds are computed on its device.
            generator: draws each frame's N of the bank's 4N points (App. A-b's resample; ``EndEffector.point_cloud``),
                on the state's device; a seed fixes the clouds (None: torch's global generator).
            convention: (3, 3) axis convention applied after ``canonical_rotation``, as ``hand.canonicalize``
                does for human hands; default ``hand.AXIS_CONVENTION``.

        Returns:
            {side: (B, N, 3)} in ``state``'s dtype; ``c = C R p_root``.
        """
        from gala_exp.geometry.hand import AXIS_CONVENTION

        joints = self.state_to_joints(state)
        C = AXIS_CONVENTION if convention is None else torch.as_tensor(convention)
        out = {}
        for side, q in joints.items():
            ee = self.end_effector(side, state.device)
            pts = ee.point_cloud(q, generator)
            R = C.to(pts) @ self.rotation(side).to(pts)
            out[side] = (pts @ R.T).to(state.dtype)
        return out

    def __repr__(self) -> str:
        return (f"Embodiment(name={self.name!r}, kind={self.kind!r}, sides={self.sides}, "
                f"state_dims={self.state_dims}, native_dim={self.native_dim})")


# ----------------------------------------------------------------------------------------------------------------
# Helpers shared by the embodiment modules.


def robosuite_gripper_file(filename: str) -> Path:
    """Path of ``robosuite/models/assets/grippers/<filename>`` inside the installed wheel, without importing robosuite
    (its import is slow and chatty)."""
    spec = importlib.util.find_spec("robosuite")
    if spec is None or not spec.submodule_search_locations:
        raise ModuleNotFoundError("robosuite is not installed; its gripper models back this embodiment "
                                  "(pip install 'robosuite>=1.5.2,<1.6')")
    path = Path(next(iter(spec.submodule_search_locations))) / "models" / "assets" / "grippers" / filename
    if not path.is_file():
        raise FileNotFoundError(f"robosuite gripper model not found: {path}")
    return path


def robosuite_gripper_text(filename: str, *, drop_duplicate_meshes: bool = False) -> tuple[str, str]:
    """(MJCF text, its directory) of a robosuite gripper model, read the way robosuite compiles it.

    robosuite merges every gripper into a world whose ``<compiler angle="radian">`` applies to it; a gripper file
    compiled on its own would be read in MuJoCo's default unit, degrees, wherever it has no compiler element of its
    own (``robotiq_gripper_85.xml``: its joint ranges "0 0.8" would become 0.8°). So the compiler angle is set to
    radian unless the file sets it. ``drop_duplicate_meshes`` keeps only the first ``<mesh>`` of each name, as
    robosuite's merge does (``robotiq_gripper_85.xml`` declares one twice). Relative paths stay relative: pass the
    directory as ``base_dir`` to ``EndEffector.from_mjcf``.
    """
    import xml.etree.ElementTree as ET

    path = robosuite_gripper_file(filename)
    root = ET.fromstring(path.read_text())
    compilers = root.findall("compiler")
    if not any(c.get("angle") is not None for c in compilers):
        if compilers:
            compilers[0].set("angle", "radian")
        else:
            root.insert(0, ET.Element("compiler", {"angle": "radian"}))
    if drop_duplicate_meshes:
        seen: set = set()
        for asset in root.iter("asset"):
            for mesh in list(asset.findall("mesh")):
                if mesh.get("name") in seen:
                    asset.remove(mesh)
                seen.add(mesh.get("name"))
    return ET.tostring(root, encoding="unicode"), str(path.parent)


def rotation_from_axes(y_dir: torch.Tensor, x_dir: torch.Tensor) -> torch.Tensor:
    """The rotation whose canonical axes follow eq. 16's construction from ỹ and x̃.

    ``z = N(x̃ × ỹ)``, ``x = N(ỹ × z)``, ``y = N(z × x)``; returns ``R`` with rows x, y, z, so that canonical
    coordinates are ``R @ p`` (the transpose of ``hand.palm_frame``'s column matrix).

    Args:
        y_dir, x_dir: (3,) float, ỹ (the finger/approach direction) and x̃ (towards the thumb/left jaw).
    """
    y_t = torch.nn.functional.normalize(y_dir.double(), dim=0)
    x_t = torch.nn.functional.normalize(x_dir.double(), dim=0)
    z = torch.linalg.cross(x_t, y_t)
    if float(z.norm()) < 1e-6:
        raise ValueError("rotation_from_axes: the two directions are parallel")
    z = z / z.norm()
    x = torch.linalg.cross(y_t, z)
    x = x / x.norm()
    y = torch.linalg.cross(z, x)
    return torch.stack((x, y, z), dim=0)


def _open_q(ee: EndEffector, q: Sequence[float] | torch.Tensor | None) -> torch.Tensor:
    if q is None:  # zero, clamped into the limits
        q = torch.zeros(ee.num_joints, dtype=torch.float64)
        q = torch.maximum(torch.minimum(q, ee.joint_limits[:, 1].double()), ee.joint_limits[:, 0].double())
    return torch.as_tensor(q, dtype=ee.dtype).reshape(1, ee.num_joints)


def hand_rotation(ee: EndEffector, mcp_links: Sequence[str], q=None) -> torch.Tensor:
    """Eq. 16 applied to a robot hand: wrist = root origin, MCPs = origins of the proximal finger links.

    Args:
        ee: the hand.
        mcp_links: the proximal link of index, middle, ring and pinky (in that order); its frame origin is the MCP
            joint when the joint sits at the link origin, as in robosuite's hands.
        q: the pose to measure at (default zero clamped into the limits: the open hand).

    Returns:
        (3, 3) float64 rotation, canonical = R @ root.
    """
    from gala_exp.geometry.hand import MCP_INDICES, palm_frame

    if len(mcp_links) != 4:
        raise ValueError(f"mcp_links must name 4 links (index, middle, ring, pinky), got {list(mcp_links)}")
    missing = [n for n in mcp_links if n not in ee.link_names]
    if missing:
        raise KeyError(f"MCP links {missing} are not links of the hand; links: {ee.link_names}")
    T = ee.to(dtype=torch.float64).link_transforms(_open_q(ee, q).double())[0]
    kp = torch.zeros(21, 3, dtype=torch.float64)  # wrist (0) at the root origin
    for k, n in zip(MCP_INDICES, mcp_links):
        kp[k] = T[ee.link_names.index(n), :3, 3]
    R, _, valid = palm_frame(kp)
    if not bool(valid):
        raise ValueError(f"degenerate MCP layout for {list(mcp_links)}: {kp[list(MCP_INDICES)].tolist()}")
    return R.T


def gripper_rotation(ee: EndEffector, left_links: Sequence[str], right_links: Sequence[str], q=None) -> torch.Tensor:
    """A parallel gripper's canonical rotation: approach (root -> finger centroid) on +y, right -> left jaw on x̃.

    Args:
        ee: the gripper.
        left_links, right_links: links of the two jaws (robosuite's "left" jaw goes to +x, the thumb side).
        q: the pose to measure at (default zero clamped into the limits).

    Returns:
        (3, 3) float64 rotation, canonical = R @ root.
    """
    missing = [n for n in (*left_links, *right_links) if n not in ee.link_names]
    if missing:
        raise KeyError(f"jaw links {missing} are not links of the gripper; links: {ee.link_names}")
    ee64 = ee.to(dtype=torch.float64)
    T = ee64.link_transforms(_open_q(ee, q).double())[0][ee64.bank_links]  # every bank point, not a subsample
    pts = (T[:, :3, :3] @ ee64.bank_points[:, :, None]).squeeze(-1) + T[:, :3, 3]
    ids = {n: i for i, n in enumerate(ee.link_names)}

    def centroid(group):
        mask = torch.isin(ee64.bank_links, torch.tensor([ids[n] for n in group]))
        return pts[mask].mean(dim=0)

    left, right = centroid(left_links), centroid(right_links)
    return rotation_from_axes(0.5 * (left + right), left - right)


# ----------------------------------------------------------------------------------------------------------------
# The registry.

_REGISTRY: dict[str, Embodiment] = {}
#: Loaded in this order, which is the id vocabulary's: human_hand, robotiq_2f85, gr1_fourier, inspire, panda_gripper,
#: xhand (ids 0..5; model parameters keyed on an id keep their meaning only if this order does).
_BUILTIN_MODULES: tuple[str, ...] = ("human", "robotiq", "fourier", "inspire", "panda", "xhand")
_builtins_loaded = False


def _load_builtins() -> None:
    global _builtins_loaded
    if _builtins_loaded:
        return
    _builtins_loaded = True
    for mod in _BUILTIN_MODULES:
        module = importlib.import_module(f"gala_exp.embodiments.{mod}")
        for factory in module.FACTORIES:
            _register(factory, overwrite=False, builtin=True)


def _register(factory, *, overwrite: bool, builtin: bool = False) -> Embodiment:
    emb = factory if isinstance(factory, Embodiment) else factory()
    if not isinstance(emb, Embodiment):
        raise TypeError(f"register: expected an Embodiment or a factory returning one, got {type(emb).__name__}")
    if emb.name in _REGISTRY and not overwrite:
        warnings.warn(f"embodiment {emb.name!r} is already registered; replacing it", UserWarning, stacklevel=3)
    _REGISTRY[emb.name] = emb
    return emb


def register(embodiment_factory: Callable[[], Embodiment] | Embodiment, *, overwrite: bool = False) -> Embodiment:
    """Add an embodiment (an :class:`Embodiment` or a zero-argument factory returning one) under its ``name``.

    A name already taken is replaced with a ``UserWarning`` (none with ``overwrite=True``). Returns the embodiment.
    """
    _load_builtins()
    return _register(embodiment_factory, overwrite=overwrite)


def unregister(name: str) -> Embodiment:
    """Remove the embodiment registered as ``name`` (its id leaves the vocabulary; later ids shift down). Returns it."""
    _load_builtins()
    if name not in _REGISTRY:
        raise KeyError(f"unregister: no embodiment {name!r}; registered: {sorted(_REGISTRY)}")
    return _REGISTRY.pop(name)


def vocabulary() -> tuple[str, ...]:
    """The embodiment id vocabulary: registered names in registration order (position = the batch's ``embodiment``
    id). Replacing an entry (``register(..., overwrite=True)``) keeps its id."""
    _load_builtins()
    return tuple(_REGISTRY)


def register_config_resolver() -> None:
    """Register the OmegaConf resolver ``gala`` (:mod:`gala_exp.resolvers`) with the keys the embodiment registry
    answers: ``${gala:embodiments}``, ``${gala:num_embodiments}`` and the GR-1 layout's
    ``${gala:gr1_released_order}`` (the data configs' state and action groups).

    Not cached: a config resolved after a :func:`register` sees the new vocabulary."""
    from gala_exp import resolvers
    from gala_exp.contracts.gr1 import RELEASED_ORDER

    resolvers.add("embodiments", lambda: list(vocabulary()))
    resolvers.add("num_embodiments", lambda: len(vocabulary()))
    resolvers.add("gr1_released_order", lambda: list(RELEASED_ORDER))
    resolvers.register_resolver()


def names() -> list[str]:
    """Registered embodiment names, sorted."""
    _load_builtins()
    return sorted(_REGISTRY)


def get(name: str) -> Embodiment:
    """The embodiment registered as ``name``; ``KeyError`` with close matches otherwise."""
    _load_builtins()
    try:
        return _REGISTRY[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_REGISTRY), n=3, cutoff=0.4)
        hint = f" Did you mean {close}?" if close else ""
        raise KeyError(f"unknown embodiment {name!r}.{hint} Registered: {sorted(_REGISTRY)}") from None
