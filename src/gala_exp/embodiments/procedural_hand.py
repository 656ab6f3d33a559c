"""A procedural articulated human hand: capsule phalanges on hinge joints, for the embedded mini corpus.

Why this exists. GALA's human data (App. A-a) is video in which a reconstructor (WiLoR) outputs, per frame and hand,
a MANO mesh (778 vertices, fixed topology) and 21 OpenPose keypoints. MANO cannot be downloaded here, so the mini
corpus (docs/design.md §4 "mini/") builds its own hand with the same two outputs:

* ``keypoints(q)``: the 21 OpenPose keypoints are exactly the joint centres of the kinematic chain (plus the
  fingertip ends of the distal capsules), so eq. 15-16 see what they would see on WiLoR output;
* ``mesh(q)``: a fixed-topology triangle surface (801 vertices, 1426 faces; MANO has 778 / 1538) tessellated from
  the same capsules, the palm as their convex hull, which goes into the hand sidecar as a reconstructor's MANO mesh
  would;
* ``mjcf()`` / ``mjcf_body()``: the same capsules (and palm hull) as an MJCF model, so MuJoCo renders the hand
  like the robots.

One parameter set drives all three, and the tests hold them together: the numpy/torch FK here equals MuJoCo's
``mj_kinematics`` on the MJCF (sites at the keypoints), and every mesh vertex lies on its MuJoCo capsule.

Kinematics (right hand; the left is its mirror image, below). The wrist frame, at rest and with an identity wrist
pose, is the world frame: the hand lies palm down (palm facing -z), fingers along +y, thumb towards -x::

           +y (fingers)
            ^        index middle ring pinky  MCPs at y ~ 8-9 cm
    thumb   |
    (-x) <--+--> +x (ulnar, pinky side)       z: out of the back of the hand (+z), palm faces -z
          wrist

Each finger has MCP abduction, MCP flexion, PIP and DIP hinges; the thumb has CMC flexion, CMC abduction, MCP and
IP. The two hinges at a MCP/CMC sit at one point, the first about the palm normal, the second about the transverse
axis it carries with it. Signs, the same for both sides:

* flexion (``*_mcp_flex``, ``*_pip``, ``*_dip``, ``thumb_mcp``, ``thumb_ip``) > 0 curls towards the palm;
* ``*_mcp_abd`` > 0 spreads a finger away from the middle finger (the middle finger: towards the thumb);
* ``thumb_cmc_flex`` > 0 swings the thumb across the palm towards the little finger, ``thumb_cmc_abd`` > 0 lifts
  it out of the palm plane to the palm side (palmar abduction); together with the fixed pronation of the thumb's
  proximal phalanx they oppose the thumb to the fingers (see the ``pinch`` pose).

The pose vector ``q`` is ``(..., J)`` with ``J = 20`` in ``JOINT_NAMES`` order (thumb, index, middle, ring, pinky;
proximal to distal, the in-palm-plane hinge of the MCP/CMC first), which is also the MJCF's joint order after the
wrist's free joint. ``rest_pose()`` (all zeros) is the open, flat hand with the fingers slightly fanned.

The wrist is a MuJoCo free joint (``qpos = [x, y, z, qw, qx, qy, qz]``): a pose is written straight into qpos
(``set_qpos``) with no inverse kinematics through six 1-DoF joints. A free joint must belong to a top-level body,
so a scene builder puts ``mjcf_body().body`` directly in ``<worldbody>``. The capsules neither collide nor carry
actuators: this is a kinematic puppet posed from recorded/procedural trajectories and rendered, not simulated.

Left hand. ``ProceduralHand("left")`` is the mirror image of the right hand across the hand's sagittal plane
(world x -> -x at rest), built with proper rotations: body offsets and capsule points are mirrored (``M p`` with
``M = diag(-1, 1, 1)``), rest rotations conjugated (``M R M``) and hinge axes mapped as pseudovectors (``-M a``), so
the same ``q`` means the same anatomical motion and ``keypoints_left(q, (p, R)) == M keypoints_right(q, (M p,
M R M))``. Palm down, fingers +y: the right thumb points to world -x, the left thumb to world +x. Eq. 16's frame
(``z = N(x̃ × ỹ)``) then points out of the palm for the right hand and out of the back for the left, as it does on
real hands (docs/design.md §3: "the palm faces +z on one side and -z on the other").

Dimensions. Rounded, approximate average-adult values (sexes pooled), in centimetres, gathered from the usual hand
anthropometry (hand length wrist crease to middle fingertip ~18-19 cm, palm breadth at the metacarpal heads ~8 cm,
phalanx proportions as in bone-length studies such as Buryanov & Kotiuk 2010): wrist -> middle MCP 9.0 cm, middle
finger MCP->PIP->DIP->tip 4.5 / 2.8 / 2.3 cm, thumb CMC->MCP->IP->tip 4.6 / 3.2 / 2.8 cm; the distal lengths run to
the fingertip surface (bone plus pad), as MANO's tip keypoints do. Radii are half the finger breadth at the joints.
Joint ranges are rounded normal active ranges of motion (e.g. MCP flexion ~90°, PIP ~110°, DIP ~80°). ``scale``
multiplies every length.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
import torch

from gala_exp.batch import SIDES
from gala_exp.geometry.hand import OPENPOSE_KEYPOINT_NAMES
from gala_exp.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix

__all__ = [
    "DIGITS",
    "FINGERS",
    "JOINT_NAMES",
    "KEYPOINT_NAMES",
    "MESH_CAP_STEPS",
    "MESH_SECTIONS",
    "OPENPOSE_BONES",
    "POSE_NAMES",
    "HandMjcf",
    "ProceduralHand",
]

DIGITS: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
FINGERS: tuple[str, ...] = DIGITS[1:]
_THUMB_JOINTS = ("cmc_flex", "cmc_abd", "mcp", "ip")
_FINGER_JOINTS = ("mcp_abd", "mcp_flex", "pip", "dip")

#: The pose vector's layout, J = 20: digit by digit, proximal to distal (= MJCF joint order after the free joint).
JOINT_NAMES: tuple[str, ...] = tuple(f"thumb_{j}" for j in _THUMB_JOINTS) + tuple(
    f"{f}_{j}" for f in FINGERS for j in _FINGER_JOINTS
)
#: OpenPose order (wrist 0; thumb 1-4 cmc..tip; index 5-8 mcp..tip; middle 9-12; ring 13-16; pinky 17-20).
KEYPOINT_NAMES: tuple[str, ...] = tuple(OPENPOSE_KEYPOINT_NAMES)
#: The OpenPose skeleton's 20 bones (parent, child) as keypoint indices.
OPENPOSE_BONES: tuple[tuple[int, int], ...] = tuple(
    (0 if k == 0 else 1 + 4 * d + k - 1, 1 + 4 * d + k) for d in range(5) for k in range(4)
)
#: Capsule tessellation: vertices around the axis, latitude steps per hemispherical cap, and the spacing of the rings
#: along the cylinder (scaled with the hand, so the topology does not depend on ``scale``).
MESH_SECTIONS = 10
MESH_CAP_STEPS = 2
_MESH_RING_SPACING_CM = 1.0

_M = np.diag([-1.0, 1.0, 1.0])  # the right -> left mirror (sagittal plane of the hand at rest)
_SKIN_RGBA = (0.87, 0.70, 0.58, 1.0)

# ---------------------------------------------------------------------------------------------------------------
# Right-hand anthropometry, centimetres (see the module docstring for the source). Wrist frame as drawn above.
# ---------------------------------------------------------------------------------------------------------------
#: MCP joint centres: a slight transverse arch (index and pinky a little to the palm side of middle and ring).
_MCP_CM = {
    "index": (-2.6, 8.7, -0.2),
    "middle": (-0.6, 9.0, 0.0),
    "ring": (1.3, 8.6, -0.2),
    "pinky": (3.0, 7.8, -0.6),
}
#: Rest fan of each finger about the palm normal, degrees (> 0 towards the thumb).
_SPLAY_DEG = {"index": 6.0, "middle": 1.0, "ring": -4.0, "pinky": -10.0}
#: MCP->PIP, PIP->DIP, DIP->fingertip surface.
_FINGER_LEN_CM = {
    "index": (4.0, 2.4, 2.1),
    "middle": (4.5, 2.8, 2.3),
    "ring": (4.2, 2.7, 2.2),
    "pinky": (3.3, 2.0, 2.0),
}
#: Capsule radii of the proximal, middle and distal phalanges.
_FINGER_RADIUS_CM = {
    "index": (1.00, 0.90, 0.80),
    "middle": (1.00, 0.92, 0.82),
    "ring": (0.95, 0.87, 0.78),
    "pinky": (0.85, 0.78, 0.70),
}
#: Metacarpal capsules run along the wrist->MCP bone from this fraction of it to the MCP.
_METACARPAL_START = 0.22
_METACARPAL_RADIUS_CM = {"index": 1.1, "middle": 1.1, "ring": 1.05, "pinky": 1.0}
#: The palm between the metacarpals: transverse capsules from the index to the little-finger metacarpal axis at
#: these fractions of the wrist->MCP bones (without them the palm would read as four separate sticks).
_PALM_WEB = (0.4, 0.62, 0.84)
_PALM_WEB_RADIUS_CM = 1.1
_PALM_WEB_PALMAR_CM = 0.4  # shifted to the palm side: the palm is thicker than the metacarpals alone
#: The carpus: one transverse capsule around the wrist keypoint.
_CARPAL_CM = ((-1.6, 0.9, -0.2), (1.9, 0.9, -0.2), 1.3)
#: Thumb: CMC (trapeziometacarpal) centre, radial and palmar of the carpus; rest direction of the metacarpal
#: (yaw from +y towards the thumb side, pitch towards the palm); fixed pronation of the phalanges about their axis.
_THUMB_CMC_CM = (-2.0, 2.6, -0.7)
_THUMB_YAW_DEG = 42.0
_THUMB_PITCH_DEG = -5.0
_THUMB_PRONATION_DEG = 60.0
_THUMB_LEN_CM = (4.6, 3.2, 2.8)  # CMC->MCP, MCP->IP, IP->tip surface
_THUMB_RADIUS_CM = (1.25, 1.05, 0.95)

#: Joint ranges, radians (rounded normal active ROM; slight hyperextension allowed where joints have it).
_THUMB_LIMITS = {"cmc_flex": (-0.5, 1.0), "cmc_abd": (-0.3, 1.3), "mcp": (-0.3, 1.1), "ip": (-0.4, 1.4)}
_FINGER_LIMITS = {"mcp_abd": (-0.35, 0.35), "mcp_flex": (-0.35, 1.6), "pip": (-0.05, 1.9), "dip": (-0.1, 1.4)}

# Named poses as {joint: angle}; unnamed joints stay 0. The finger angles are set by hand; the thumb angles were found
# by minimising a thumb-tip target (pinch: 1.3 cm from the index tip; fist/point: over the curled fingers' middle
# phalanges; grasp: opposite the fingers) plus a capsule interpenetration penalty, then checked in renders.
_CURL = {"mcp_flex": 1.45, "pip": 1.75, "dip": 1.0}
_RELAXED = {"mcp_flex": 0.5, "pip": 0.6, "dip": 0.3}
# The thumb folded across the middle phalanges of the curled index and middle fingers.
_THUMB_OVER_FINGERS = {"thumb_cmc_flex": 0.37, "thumb_cmc_abd": 0.6, "thumb_mcp": 0.68, "thumb_ip": 1.03}
_POSES: dict[str, dict[str, float]] = {
    "open": {},
    "fist": {
        **{f"{f}_{j}": a for f in FINGERS for j, a in _CURL.items()},
        **_THUMB_OVER_FINGERS,
    },
    "grasp": {  # a power grasp around a ~5 cm cylinder
        **{f"{f}_{j}": a for f in FINGERS for j, a in {"mcp_flex": 0.75, "pip": 1.05, "dip": 0.6}.items()},
        "thumb_cmc_flex": -0.33, "thumb_cmc_abd": 0.64, "thumb_mcp": 0.95, "thumb_ip": 1.0,
    },
    "pinch": {  # thumb tip to index tip; the other fingers relaxed
        "index_mcp_flex": 0.7, "index_pip": 0.75, "index_dip": 0.45,
        **{f"{f}_{j}": a for f in ("middle", "ring", "pinky") for j, a in _RELAXED.items()},
        "thumb_cmc_flex": 0.1, "thumb_cmc_abd": 0.37, "thumb_mcp": 0.65, "thumb_ip": 0.37,
    },
    "point": {  # index extended, the others curled, thumb over the middle finger
        **{f"{f}_{j}": a for f in ("middle", "ring", "pinky") for j, a in _CURL.items()},
        **_THUMB_OVER_FINGERS,
    },
    "wave": {  # open and spread
        "index_mcp_abd": 0.3, "middle_mcp_abd": 0.0, "ring_mcp_abd": 0.25, "pinky_mcp_abd": 0.35,
        **{f"{f}_mcp_flex": -0.1 for f in FINGERS},
        "thumb_cmc_flex": -0.35, "thumb_cmc_abd": -0.1,
    },
}
_POSES["release"] = _POSES["open"]
#: Every name ``ProceduralHand.pose`` accepts.
POSE_NAMES: tuple[str, ...] = tuple(_POSES)


class HandMjcf(NamedTuple):
    """The MJCF pieces a scene builder pastes into its own model.

    ``asset``: ``<material>`` element(s), inside the scene's ``<asset>``.
    ``default``: one ``<default class=...>`` element, inside the scene's top-level ``<default>``.
    ``body``: the hand's root ``<body>`` (with the free joint), directly inside ``<worldbody>``.
    """

    asset: str
    default: str
    body: str


def _rot(axis: str, deg: float) -> np.ndarray:
    """(3, 3) rotation about a coordinate axis by ``deg`` degrees (right-handed)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    r = np.eye(3)
    r[i, i], r[i, j], r[j, i], r[j, j] = c, -s, s, c
    return r


def _fmt(v) -> str:
    """Numbers for MJCF text, at full double precision so MuJoCo's kinematics match ours to ~1e-15."""
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(v))


def _capsule_surface(length: float, radius: float, ring_spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """A closed capsule surface along +z from z = 0 to z = ``length`` (the cap centres), outward faces.

    Returns (V_c, 3) float64 vertices and (F_c, 3) int64 faces. trimesh revolves the profile: a pole, MESH_CAP_STEPS
    latitude steps per cap and rings every ~``ring_spacing`` along the cylinder (trimesh's own capsule has none
    there, which leaves faces as long as the bone and keeps ``trim_hidden`` from dropping any of them).
    """
    import trimesh

    theta = np.linspace(-0.5 * np.pi, 0.0, MESH_CAP_STEPS + 1)
    bottom = np.stack([radius * np.cos(theta), radius * np.sin(theta)], axis=1)  # (radius, z), pole first
    n = max(1, int(math.floor(length / ring_spacing + 0.5 + 1e-6)))  # ties round up, whatever the last bit says
    inner = np.linspace(0.0, length, n + 1)[1:-1]
    cylinder = np.stack([np.full_like(inner, radius), inner], axis=1)
    top = bottom[::-1] * (1.0, -1.0) + (0.0, length)
    profile = np.concatenate([bottom, cylinder, top])
    profile[[0, -1], 0] = 0.0  # exact poles, so revolve merges them into one vertex each
    mesh = trimesh.creation.revolve(profile, sections=MESH_SECTIONS)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def _point_segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) points -> (...) distance to the segment a-b (a point when a == b)."""
    d = b - a
    dd = float(d @ d)
    t = np.clip(((points - a) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(points.shape[:-1])
    return np.linalg.norm(points - (a + t[..., None] * d), axis=-1)


@functools.cache
def _unit_hand(side: str, trim_hidden: bool) -> ProceduralHand:
    return ProceduralHand(side, 1.0, trim_hidden)


class ProceduralHand:
    """An articulated adult hand of 23 capsules: 21 OpenPose keypoints, a fixed-topology mesh and an MJCF model.

    Args:
        side: ``"right"`` or ``"left"`` (the mirror image of the right hand, see the module docstring).
        scale: multiplies every length (1.0 = average adult, metres).
        trim_hidden: make the palm one convex hull and drop the faces that lie inside the hand in every pose
            (default; ~25% of the area stays hidden, pose-dependently, at the joints). False keeps every capsule a
            closed convex surface: 1566 vertices, about half of the area inside the hand.

    Attributes:
        joint_names: the pose vector's joint names (``JOINT_NAMES``), J = 20; MJCF names add a prefix.
        joint_limits: (J, 2) float64, radians, [lower, upper].
        keypoint_names: ``KEYPOINT_NAMES`` (OpenPose order).
        body_names, capsule_names: MJCF body / geom names without the prefix; capsules in mesh order.
        capsule_radius: (C,) float64 metres, C = 23 (carpus, 4 metacarpals, 3 palm webs, 15 phalanges).
        vertex_capsule: (V,) int64, the capsule each mesh vertex lies on (V = 801); faces: (F, 3) int64.
    """

    def __init__(self, side: str = "right", scale: float = 1.0, trim_hidden: bool = True):
        if side not in SIDES:
            raise ValueError(f"side must be 'right' or 'left', got {side!r}")
        try:
            ok = math.isfinite(float(scale)) and float(scale) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise ValueError(f"scale must be a positive finite number, got {scale!r}")
        self.side = side
        self.scale = float(scale)
        self.trim_hidden = bool(trim_hidden)
        self.joint_names: list[str] = list(JOINT_NAMES)
        self.keypoint_names: list[str] = list(KEYPOINT_NAMES)
        self._build_right(0.01 * self.scale)
        if side == "left":
            self._mirror()
        if self.scale == 1.0:
            self._build_mesh_template()
        else:  # the unit hand's template, scaled: the topology must not depend on floating-point ties in scale
            unit = _unit_hand(side, self.trim_hidden)
            self._template = unit._template * self.scale
            self.faces, self.vertex_capsule = unit.faces.copy(), unit.vertex_capsule.copy()
            self._vertex_body = unit._vertex_body.copy()
            self._palm_hull = None if unit._palm_hull is None else (unit._palm_hull[0] * self.scale,
                                                                    unit._palm_hull[1].copy())
        # torch copies of the constants, moved to the caller's device/dtype on use.
        self._t_axis = torch.from_numpy(self._axis)
        self._t_body_pos = torch.from_numpy(self._body_pos)
        self._t_body_rot = torch.from_numpy(self._body_rot)
        self._t_kp_body = torch.from_numpy(self._kp_body)
        self._t_kp_local = torch.from_numpy(self._kp_local)
        self._t_template = torch.from_numpy(self._template)
        self._t_vertex_body = torch.from_numpy(self._vertex_body)

    # -- construction -------------------------------------------------------------------------------------------
    def _build_right(self, cm: float) -> None:
        """Fill the kinematic tree, keypoints and capsules of the right hand (metres, via ``cm`` = 1 cm)."""
        names, parents, pos, rot, joints = [], [], [], [], []
        axis = np.zeros((len(JOINT_NAMES), 3))
        limits = np.zeros((len(JOINT_NAMES), 2))
        kp_body, kp_local = [0] * 21, [np.zeros(3)] * 21
        caps: list[tuple[str, int, np.ndarray, np.ndarray, float]] = []  # name, body, p0, p1, radius
        jidx = {n: i for i, n in enumerate(JOINT_NAMES)}
        flex = np.array([-1.0, 0.0, 0.0])  # Rx(-q): +y (the bone) turns towards -z, the palm

        def body(name, parent, p, r, jnames):
            names.append(name)
            parents.append(parent)
            pos.append(np.asarray(p, float))
            rot.append(r)
            joints.append(tuple(jidx[j] for j in jnames))
            return len(names) - 1

        wrist = body("wrist", -1, np.zeros(3), np.eye(3), ())
        (a, b, r) = _CARPAL_CM
        caps.append(("carpus", wrist, np.array(a) * cm, np.array(b) * cm, r * cm))
        for f in FINGERS:
            mcp = np.array(_MCP_CM[f]) * cm
            caps.append((f"{f}_metacarpal", wrist, _METACARPAL_START * mcp, mcp, _METACARPAL_RADIUS_CM[f] * cm))
        for i, t in enumerate(_PALM_WEB):
            a, b = ((t * np.array(_MCP_CM[f]) - (0.0, 0.0, _PALM_WEB_PALMAR_CM)) * cm for f in ("index", "pinky"))
            caps.append((f"palm_{i}", wrist, a, b, _PALM_WEB_RADIUS_CM * cm))

        chains = [("thumb", _THUMB_CMC_CM, _rot("z", _THUMB_YAW_DEG) @ _rot("x", _THUMB_PITCH_DEG),
                   _THUMB_LEN_CM, _THUMB_RADIUS_CM, ("metacarpal", "proximal", "distal"))]
        chains += [(f, _MCP_CM[f], _rot("z", _SPLAY_DEG[f]), _FINGER_LEN_CM[f], _FINGER_RADIUS_CM[f],
                    ("proximal", "middle", "distal")) for f in FINGERS]
        for d, (digit, base_cm, base_rot, lens, radii, segs) in enumerate(chains):
            jn = [f"{digit}_{j}" for j in (_THUMB_JOINTS if digit == "thumb" else _FINGER_JOINTS)]
            for j in jn:
                limits[jidx[j]] = (_THUMB_LIMITS if digit == "thumb" else _FINGER_LIMITS)[j.split("_", 1)[1]]
            if digit == "thumb":
                # cmc_flex about the palm normal (towards the little finger = Rz(-q)), then palmar abduction.
                axis[jidx[jn[0]]], axis[jidx[jn[1]]] = (0.0, 0.0, -1.0), flex
                proximal_rot = _rot("y", -_THUMB_PRONATION_DEG)  # pronation: the pad turns towards the fingers
            else:
                # abduction about the palm normal, away from the middle finger (the middle finger: radially).
                axis[jidx[jn[0]]] = (0.0, 0.0, 1.0 if digit in ("index", "middle") else -1.0)
                axis[jidx[jn[1]]] = flex
                proximal_rot = np.eye(3)
            axis[jidx[jn[2]]] = axis[jidx[jn[3]]] = flex
            l1, l2, l3 = (x * cm for x in lens)
            r1, r2, r3 = (x * cm for x in radii)
            b1 = body(f"{digit}_{segs[0]}", wrist, np.array(base_cm) * cm, base_rot, jn[:2])
            b2 = body(f"{digit}_{segs[1]}", b1, (0.0, l1, 0.0), proximal_rot, jn[2:3])
            b3 = body(f"{digit}_{segs[2]}", b2, (0.0, l2, 0.0), np.eye(3), jn[3:4])
            y = np.array([0.0, 1.0, 0.0])
            caps += [(f"{digit}_{segs[0]}", b1, np.zeros(3), l1 * y, r1),
                     (f"{digit}_{segs[1]}", b2, np.zeros(3), l2 * y, r2),
                     # the distal capsule's far surface point is the fingertip keypoint
                     (f"{digit}_{segs[2]}", b3, np.zeros(3), (l3 - r3) * y, r3)]
            k0 = 1 + 4 * d
            kp_body[k0:k0 + 4] = [b1, b2, b3, b3]
            kp_local[k0:k0 + 4] = [np.zeros(3), np.zeros(3), np.zeros(3), l3 * y]

        self.body_names: list[str] = names
        self._body_parent = np.array(parents, dtype=np.int64)
        self._body_pos = np.stack(pos)
        self._body_rot = np.stack(rot)
        self._body_joints = joints
        self._axis = axis
        self.joint_limits = limits
        self._kp_body = np.array(kp_body, dtype=np.int64)
        self._kp_local = np.stack(kp_local)
        self.capsule_names: list[str] = [c[0] for c in caps]
        self._cap_body = np.array([c[1] for c in caps], dtype=np.int64)
        self._cap_p0 = np.stack([c[2] for c in caps])
        self._cap_p1 = np.stack([c[3] for c in caps])
        self.capsule_radius = np.array([c[4] for c in caps])
        # FK below assumes parents come first; mesh() assumes capsules grouped by body (they are, by construction).
        assert all(p < i for i, p in enumerate(parents)) and np.all(np.diff(self._cap_body) >= 0)

    def _mirror(self) -> None:
        """Right -> left: mirror points, conjugate rotations, map hinge axes as pseudovectors (``-M a``)."""
        m = _M
        self._body_pos = self._body_pos @ m
        self._body_rot = m @ self._body_rot @ m
        self._axis = -self._axis @ m
        self._kp_local = self._kp_local @ m
        self._cap_p0, self._cap_p1 = self._cap_p0 @ m, self._cap_p1 @ m

    def _build_mesh_template(self) -> None:
        """The fixed-topology surface: every capsule tessellated in its body's frame (``_capsule_surface``).

        With ``trim_hidden`` (the default) two things keep the area-weighted surface sampling of App. A-a from
        putting points inside the hand, as it would not on a MANO mesh:

        * the palm (all capsules of the wrist body, rigid with respect to each other) becomes the convex hull of
          their tessellations: one closed surface instead of eight overlapping ones, its vertices still vertices
          of the palm capsules;
        * a finger or thumb face is dropped when all three of its vertices lie strictly inside a ball that stays
          put relative to it for every pose: the ball around its joint centre that the neighbouring body's capsule
          contains (a phalanx's proximal cap sits inside the ball its parent's capsule ends in). Such a face is
          inside the hand in every pose, so the outer surface is unchanged.

        What remains hidden depends on the pose (e.g. the parts of a knuckle's cap inside the next phalanx), so no
        fixed topology can drop it. The left hand's template is the right's mirrored vertex for vertex (faces
        re-wound to keep normals outward), so the two meshes correspond like MANO's left and right hands do.
        """
        import trimesh
        from scipy.spatial import cKDTree

        # Work on the right hand's geometry; the left is mirrored at the end.
        m = _M if self.side == "left" else np.eye(3)
        p0s, p1s, radii = self._cap_p0 @ m, self._cap_p1 @ m, self.capsule_radius
        body_pos = self._body_pos @ m
        spacing = _MESH_RING_SPACING_CM * 0.01 * self.scale
        tessellations = []  # per capsule: (V_c, 3) vertices in its body's frame, (F_c, 3) local faces
        for p0, p1, r in zip(p0s, p1s, radii):
            length = float(np.linalg.norm(p1 - p0))
            v, f = _capsule_surface(length, float(r), ring_spacing=spacing)
            z = (p1 - p0) / length
            x = np.cross([0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0], z)
            x /= np.linalg.norm(x)
            frame = np.stack([x, np.cross(z, x), z], axis=1)  # columns: template axes in the body frame
            tessellations.append((p0 + v @ frame.T, f))

        pieces = []  # (vertices, local faces, vertex_capsule)
        palm = [c for c in range(len(radii)) if self._cap_body[c] == 0]
        if self.trim_hidden:
            points = np.concatenate([tessellations[c][0] for c in palm])
            owner = np.concatenate([np.full(len(tessellations[c][0]), c) for c in palm])
            hull = trimesh.convex.convex_hull(points)  # outward faces
            dist, idx = cKDTree(points).query(hull.vertices)
            assert dist.max() < 1e-12  # hull vertices are input points
            pieces.append((points[idx], np.asarray(hull.faces, dtype=np.int64), owner[idx]))
            # Balls around joint centres, per body: (centre in that body's frame, radius).
            balls: dict[int, list[tuple[np.ndarray, float]]] = {}

            def depth(point, body):  # how deep `point` (body frame) lies inside the capsules of `body`
                return max(radii[i] - _point_segment_distance(point, p0s[i], p1s[i])
                           for i in range(len(radii)) if self._cap_body[i] == body)

            for b, parent in enumerate(self._body_parent.tolist()):
                if parent >= 0:
                    if (rho := depth(body_pos[b], parent)) > 0:  # the ball the parent holds around the joint
                        balls.setdefault(b, []).append((np.zeros(3), rho))
                    if (rho := depth(np.zeros(3), b)) > 0:  # and the one the child holds
                        balls.setdefault(parent, []).append((body_pos[b], rho))
            margin = 1e-6 * self.scale  # strictly inside: coincident surfaces are both kept
            for c in range(len(radii)):
                if c in palm:
                    continue
                v, f = tessellations[c]
                hidden = np.zeros(len(f), dtype=bool)
                for centre, rho in balls.get(int(self._cap_body[c]), []):
                    hidden |= (np.linalg.norm(v[f] - centre, axis=-1) < rho - margin).all(axis=1)
                f = f[~hidden]
                used = np.unique(f)
                remap = np.full(len(v), -1, dtype=np.int64)
                remap[used] = np.arange(len(used))
                pieces.append((v[used], remap[f], np.full(len(used), c)))
        else:
            pieces = [(v, f, np.full(len(v), c)) for c, (v, f) in enumerate(tessellations)]

        verts, faces, vcap, offset = [], [], [], 0
        for v, f, owner in pieces:
            verts.append(v)
            faces.append(f + offset)
            vcap.append(owner)
            offset += len(v)
        template, faces_arr = np.concatenate(verts), np.concatenate(faces)
        if self.side == "left":
            template, faces_arr = template @ _M, faces_arr[:, ::-1]  # mirror; keep the normals outward
        self._template = np.ascontiguousarray(template)
        self.faces = np.ascontiguousarray(faces_arr, dtype=np.int64)
        self.vertex_capsule = np.concatenate(vcap).astype(np.int64)
        self._vertex_body = self._cap_body[self.vertex_capsule]
        # The palm hull in the wrist frame, for the MJCF (MuJoCo renders the same surface the mesh has).
        n_palm = len(pieces[0][0]) if self.trim_hidden else 0
        self._palm_hull = (template[:n_palm], faces_arr[: len(pieces[0][1])]) if self.trim_hidden else None

    # -- poses --------------------------------------------------------------------------------------------------
    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_vertices(self) -> int:
        return len(self._template)

    def rest_pose(self) -> np.ndarray:
        """(J,) float64 zeros: the open, flat hand."""
        return np.zeros(self.num_joints)

    def pose(self, name: str) -> np.ndarray:
        """(J,) float64 named pose, one of ``POSE_NAMES``: open, fist, grasp, pinch, point, wave, release."""
        if name not in _POSES:
            raise KeyError(f"unknown hand pose {name!r}; known: {', '.join(POSE_NAMES)}")
        q = self.rest_pose()
        for joint, angle in _POSES[name].items():
            q[self.joint_names.index(joint)] = angle
        return q

    def clip(self, q):
        """Clamp ``q`` (..., J) into ``joint_limits`` (FK and MuJoCo kinematics themselves do not clamp)."""
        lo, hi = self.joint_limits[:, 0], self.joint_limits[:, 1]
        if isinstance(q, torch.Tensor):
            return torch.clamp(q, torch.as_tensor(lo, dtype=q.dtype, device=q.device),
                               torch.as_tensor(hi, dtype=q.dtype, device=q.device))
        return np.clip(q, lo, hi)

    # -- forward kinematics -------------------------------------------------------------------------------------
    def _prepare(self, finger_q, wrist_pose):
        """-> q (*B, J), wrist_R (*B, 3, 3), wrist_p (*B, 3) as broadcast torch tensors, and whether to return numpy."""
        as_numpy = not isinstance(finger_q, torch.Tensor)
        q = torch.from_numpy(np.asarray(finger_q, dtype=np.float64)) if as_numpy else finger_q
        if not q.is_floating_point():
            q = q.to(torch.get_default_dtype())
        if q.ndim < 1 or q.shape[-1] != self.num_joints:
            raise ValueError(f"finger_q must be (..., {self.num_joints}) in joint_names order, got {tuple(q.shape)}")
        if not bool(torch.isfinite(q).all()):
            raise ValueError("finger_q contains non-finite values")

        def t(x):
            return torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x).to(q)

        if wrist_pose is None:
            rot, pos = torch.eye(3, dtype=q.dtype, device=q.device), torch.zeros(3, dtype=q.dtype, device=q.device)
        elif isinstance(wrist_pose, (tuple, list)) and len(wrist_pose) == 2:
            pos, rot = t(wrist_pose[0]), t(wrist_pose[1])
            if rot.shape[-1:] == (4,):
                if bool((rot.norm(dim=-1) < 1e-12).any()):
                    raise ValueError("wrist quaternion has zero norm")
                rot = quaternion_to_matrix(rot)
            elif rot.shape[-2:] != (3, 3):
                raise ValueError(
                    f"wrist rotation must be (..., 3, 3) or a (..., 4) wxyz quaternion, got {tuple(rot.shape)}")
            if pos.shape[-1:] != (3,):
                raise ValueError(f"wrist position must be (..., 3), got {tuple(pos.shape)}")
        else:
            tf = t(wrist_pose)
            if tf.shape[-2:] != (4, 4):
                raise ValueError("wrist_pose must be None, (position (..., 3), rotation (..., 3, 3) | quaternion "
                                 f"(..., 4) wxyz) or a (..., 4, 4) transform; got {type(wrist_pose).__name__}")
            rot, pos = tf[..., :3, :3], tf[..., :3, 3]
        if not (bool(torch.isfinite(rot).all()) and bool(torch.isfinite(pos).all())):
            raise ValueError("wrist_pose contains non-finite values")
        try:
            batch = torch.broadcast_shapes(q.shape[:-1], rot.shape[:-2], pos.shape[:-1])
        except RuntimeError:
            raise ValueError(f"batch shapes do not broadcast: finger_q {tuple(q.shape)}, wrist rotation "
                             f"{tuple(rot.shape)}, wrist position {tuple(pos.shape)}") from None
        return (q.expand(*batch, -1), rot.expand(*batch, 3, 3), pos.expand(*batch, 3)), as_numpy

    def _fk(self, q: torch.Tensor, wrist_r: torch.Tensor, wrist_p: torch.Tensor):
        """World frames of every body: (*B, NB, 3, 3) rotations and (*B, NB, 3) origins."""
        axis = self._t_axis.to(q)
        # Rodrigues for all J hinges at once: R = I + sin(q) K + (1 - cos(q)) K^2, K = [axis]x.
        k = torch.zeros(len(axis), 3, 3, dtype=q.dtype, device=q.device)
        k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axis[:, 2], axis[:, 1], -axis[:, 0]
        k = k - k.transpose(-1, -2)
        s, c = torch.sin(q)[..., None, None], torch.cos(q)[..., None, None]
        rj = torch.eye(3, dtype=q.dtype, device=q.device) + s * k + (1 - c) * (k @ k)  # (*B, J, 3, 3)
        body_pos, body_rot = self._t_body_pos.to(q), self._t_body_rot.to(q)
        rs, ps = [], []
        for b, parent in enumerate(self._body_parent.tolist()):
            if parent < 0:  # the root's own offset is the identity: the wrist pose is its frame
                r, p = wrist_r, wrist_p
            else:
                r = rs[parent] @ body_rot[b]
                p = ps[parent] + (rs[parent] @ body_pos[b, :, None])[..., 0]
            for j in self._body_joints[b]:  # MuJoCo applies a body's joints in order, each in the rotated frame
                r = r @ rj[..., j, :, :]
            rs.append(r)
            ps.append(p)
        return torch.stack(rs, dim=-3), torch.stack(ps, dim=-2)

    def keypoints(self, finger_q, wrist_pose=None):
        """21 OpenPose keypoints by forward kinematics.

        Args:
            finger_q: (..., J) joint angles, radians, ``joint_names`` order; numpy or torch.
            wrist_pose: None (identity at the origin), ``(position (..., 3), rotation (..., 3, 3) or quaternion
                (..., 4) w x y z)``, or a (..., 4, 4) transform of the wrist frame in the world; broadcast with q.
        Returns:
            (..., 21, 3) world-frame keypoints, metres: numpy float64 for numpy input, else torch in q's dtype/device.
        """
        (q, wr, wp), as_numpy = self._prepare(finger_q, wrist_pose)
        r, p = self._fk(q, wr, wp)
        kb = self._t_kp_body.to(q.device)
        kp = p[..., kb, :] + (r[..., kb, :, :] @ self._t_kp_local.to(q)[..., None])[..., 0]
        return kp.numpy() if as_numpy else kp

    def mesh(self, finger_q, wrist_pose=None):
        """The posed hand surface, fixed topology (the hand sidecar's ``vertices``/``faces``).

        Args: as ``keypoints``.
        Returns:
            vertices: (..., V, 3) float32 world frame, metres (V = 801; numpy for numpy input, else torch on q's
                device); vertex ``i`` lies on capsule ``vertex_capsule[i]``.
            faces: (F, 3) int64, F = 1426, outward-facing, the same for every pose (numpy, or torch on q's device).
        The surface covers the union of the capsules (the palm hull and 15 phalanges) without being one manifold:
        where phalanges meet, some faces lie inside the neighbour for some poses (see ``_build_mesh_template``).
        """
        (q, wr, wp), as_numpy = self._prepare(finger_q, wrist_pose)
        r, p = self._fk(q, wr, wp)
        vb = self._t_vertex_body.to(q.device)
        verts = p[..., vb, :] + (r[..., vb, :, :] @ self._t_template.to(q)[..., None])[..., 0]
        if as_numpy:
            return verts.numpy().astype(np.float32), self.faces.copy()
        return verts.to(torch.float32), torch.from_numpy(self.faces).to(q.device)

    # -- MuJoCo -------------------------------------------------------------------------------------------------
    def default_prefix(self) -> str:
        """The MJCF name prefix used when none is given: ``"right_"`` or ``"left_"``."""
        return f"{self.side}_"

    def mjcf_body(self, name_prefix: str | None = None, pos=(0.0, 0.0, 0.0), quat=(1.0, 0.0, 0.0, 0.0),
                  angle: str = "radian") -> HandMjcf:
        """The hand as MJCF pieces to compose into a scene (see ``HandMjcf`` for where each goes).

        Every name (bodies, joints, geoms, sites, material, default class) starts with ``name_prefix``
        (default ``"<side>_"``), so a right and a left hand share a scene. ``pos``/``quat`` (w x y z) place the
        wrist at qpos0. ``angle`` must match the scene's ``<compiler angle=...>`` (MuJoCo's default is degree):
        joint ranges are written in that unit. Keypoint sites are named ``<prefix><keypoint name>`` (group 4,
        hidden in renders); capsule geoms ``<prefix><capsule name>`` (group 1, no contacts). With ``trim_hidden``
        the palm renders as the mesh geom ``<prefix>palm`` (asset ``<prefix>palm``, the same hull ``mesh()`` has)
        and its capsules are kept hidden in group 3.
        """
        if angle not in ("radian", "degree"):
            raise ValueError(f"angle must be 'radian' or 'degree', got {angle!r}")
        pre = self.default_prefix() if name_prefix is None else name_prefix
        cls, mat = f"{pre}hand", f"{pre}skin"
        unit = 1.0 if angle == "radian" else 180.0 / math.pi
        asset = f'<material name="{mat}" rgba="{_fmt(_SKIN_RGBA)}" specular="0.15" shininess="0.2" reflectance="0"/>'
        if self._palm_hull is not None:  # MuJoCo renders the palm as the mesh has it: the hull of its capsules
            hv, hf = self._palm_hull
            asset += f'\n<mesh name="{pre}palm" vertex="{_fmt(hv.ravel())}" face="{" ".join(map(str, hf.ravel()))}"/>'
        default = (
            f'<default class="{cls}">'
            f'<joint type="hinge" limited="true" damping="0.05" armature="0.001"/>'
            f'<geom type="capsule" material="{mat}" contype="0" conaffinity="0" group="1" density="1000"/>'
            f'<site type="sphere" size="{_fmt(0.003 * self.scale)}" rgba="0.1 0.3 0.9 1" group="4"/>'
            f"</default>"
        )
        children: dict[int, list[int]] = {}
        for b, parent in enumerate(self._body_parent.tolist()):
            children.setdefault(parent, []).append(b)
        kp_of_body: dict[int, list[int]] = {}
        for k, b in enumerate(self._kp_body.tolist()):
            kp_of_body.setdefault(b, []).append(k)

        def emit(b: int, depth: int) -> list[str]:
            ind = "  " * depth
            if b == 0:
                lines = [f'{ind}<body name="{pre}{self.body_names[b]}" childclass="{cls}" pos="{_fmt(pos)}" '
                         f'quat="{_fmt(quat)}">', f'{ind}  <freejoint name="{pre}wrist_free"/>']
            else:
                lines = [f'{ind}<body name="{pre}{self.body_names[b]}" pos="{_fmt(self._body_pos[b])}" '
                         f'quat="{_fmt(matrix_to_quaternion(torch.from_numpy(self._body_rot[b])).numpy())}">']
            for j in self._body_joints[b]:
                lo, hi = self.joint_limits[j] * unit
                lines.append(f'{ind}  <joint name="{pre}{self.joint_names[j]}" axis="{_fmt(self._axis[j])}" '
                             f'range="{_fmt((lo, hi))}"/>')
            hull_palm = b == 0 and self._palm_hull is not None
            if hull_palm:
                lines.append(f'{ind}  <geom name="{pre}palm" type="mesh" mesh="{pre}palm"/>')
            for c in np.flatnonzero(self._cap_body == b):
                # With the hull palm, the palm's capsules stay in the model (hidden, group 3) as its primitives.
                hide = ' group="3" rgba="0.8 0.6 0.5 0.3"' if hull_palm else ""
                lines.append(f'{ind}  <geom name="{pre}{self.capsule_names[c]}" '
                             f'fromto="{_fmt(np.concatenate([self._cap_p0[c], self._cap_p1[c]]))}" '
                             f'size="{_fmt(self.capsule_radius[c])}"{hide}/>')
            for k in kp_of_body.get(b, []):
                lines.append(f'{ind}  <site name="{pre}{self.keypoint_names[k]}" pos="{_fmt(self._kp_local[k])}"/>')
            for child in children.get(b, []):
                lines += emit(child, depth + 1)
            lines.append(f"{ind}</body>")
            return lines

        return HandMjcf(asset=asset, default=default, body="\n".join(emit(0, 0)))

    def mjcf(self, name_prefix: str | None = None, camera: bool = True) -> str:
        """A complete MJCF model of the hand alone: radian angles, no gravity, a light, optionally a camera.

        The camera ``<prefix>overhead`` looks straight down on the hand at its rest placement (wrist at the origin,
        palm down, fingers +y; the whole hand in view): image x = world x, image up = world +y.
        qpos layout: ``[wrist x y z, qw qx qy qz, q (J)]`` (``ProceduralHand.qpos``).
        """
        pre = self.default_prefix() if name_prefix is None else name_prefix
        parts = self.mjcf_body(pre)
        s = self.scale
        cam = (f'<camera name="{pre}overhead" pos="{_fmt((0.0, 0.09 * s, 0.45 * s))}" xyaxes="1 0 0 0 1 0" fovy="45"/>'
               if camera else "")
        return f"""<mujoco model="{pre}procedural_hand">
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.35 0.35 0.35" specular="0.05 0.05 0.05"/>
  </visual>
  <default>{parts.default}</default>
  <asset>{parts.asset}</asset>
  <worldbody>
    <light name="{pre}key" pos="{_fmt((0.1 * s, 0.0, 0.6 * s))}" dir="{_fmt((-0.15, 0.15, -1.0))}" directional="true"
           diffuse="0.55 0.55 0.55" specular="0.1 0.1 0.1"/>
    {cam}
{parts.body}
  </worldbody>
</mujoco>
"""

    def qpos(self, finger_q, wrist_pos=(0.0, 0.0, 0.0), wrist_quat=(1.0, 0.0, 0.0, 0.0)) -> np.ndarray:
        """(..., 7 + J) float64 qpos of the standalone ``mjcf()`` model: wrist position, wxyz quaternion, q."""
        q = np.asarray(finger_q, dtype=np.float64)
        if q.shape[-1:] != (self.num_joints,):
            raise ValueError(f"finger_q must be (..., {self.num_joints}), got {q.shape}")
        pos = np.broadcast_to(np.asarray(wrist_pos, dtype=np.float64), (*q.shape[:-1], 3))
        quat = np.broadcast_to(np.asarray(wrist_quat, dtype=np.float64), (*q.shape[:-1], 4))
        return np.concatenate([pos, quat / np.linalg.norm(quat, axis=-1, keepdims=True), q], axis=-1)

    def set_qpos(self, model, data, finger_q, wrist_pos=(0.0, 0.0, 0.0), wrist_quat=(1.0, 0.0, 0.0, 0.0),
                 name_prefix: str | None = None) -> None:
        """Write one pose of this hand into ``data.qpos`` of any model containing ``mjcf_body(name_prefix)``.

        Args:
            model, data: ``mujoco.MjModel`` / ``mujoco.MjData``.
            finger_q: (J,) radians, ``joint_names`` order.
            wrist_pos: (3,) metres; wrist_quat: (4,) w x y z (normalised here).
        Joints are looked up by name, so the hand may sit anywhere in a larger scene. Call ``mujoco.mj_kinematics``
        (or ``mj_forward``) afterwards.
        """
        pre = self.default_prefix() if name_prefix is None else name_prefix
        qp = self.qpos(finger_q, wrist_pos, wrist_quat)
        if qp.ndim != 1:
            raise ValueError(f"set_qpos takes one pose: finger_q (J,), got {np.shape(finger_q)}")
        names = [f"{pre}wrist_free"] + [pre + n for n in self.joint_names]
        adrs = []
        for name in names:
            try:
                adrs.append(int(model.joint(name).qposadr[0]))
            except KeyError:
                raise KeyError(f'no joint "{name}" in the model: is the {self.side} hand there with prefix '
                               f'"{pre}"?') from None
        data.qpos[adrs[0]:adrs[0] + 7] = qp[:7]
        data.qpos[adrs[1:]] = qp[7:]
