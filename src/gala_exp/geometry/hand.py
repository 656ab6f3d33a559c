"""Human-hand keypoint layouts and the palm-aligned canonical frame (App. A-a, eq. 15-16).

Two keypoint layouts meet in this project:

* **OpenPose order** (21 points), what WiLoR and manopth output and what every function here expects::

      0 wrist
      1-4   thumb   (cmc, mcp, ip, tip)
      5-8   index   (mcp, pip, dip, tip)
      9-12  middle  (mcp, pip, dip, tip)
      13-16 ring    (mcp, pip, dip, tip)
      17-20 pinky   (mcp, pip, dip, tip)

* **MANO's native order**: the 16 kinematic joints of the MANO model (0 wrist, 1-3 index, 4-6 middle, 7-9 pinky,
  10-12 ring, 13-15 thumb) followed by five fingertips read off mesh vertices, in the order thumb, index, middle,
  ring, pinky. The tip vertex ids commonly used (manopth's) are ``MANO_TIP_VERTEX_IDS = (745, 317, 444, 556, 673)``;
  other codebases pick neighbouring vertices, which moves the tips by a millimetre or so.

``mano_to_openpose`` converts the second into the first.

The canonical frame (eq. 16), with ``N(v) = v / |v|``, wrist ``w``, MCP mean ``k̄`` (eq. 15)::

    ỹ = N(k̄ - w)          x̃ = N(k_idx - k_pky)
    z = N(x̃ × ỹ)          x = N(ỹ × z)          y = N(z × x)

``R = [x | y | z]`` (columns) maps canonical to world coordinates; a point ``p`` has canonical coordinates
``C R^T (p - w)`` where ``C`` is the fixed axis convention of App. A-a (``AXIS_CONVENTION``).
"""

from __future__ import annotations

import torch

__all__ = [
    "AXIS_CONVENTION",
    "FINGERTIP_INDICES",
    "INDEX_MCP",
    "MANO_KEYPOINT_NAMES",
    "MANO_TIP_VERTEX_IDS",
    "MANO_TO_OPENPOSE",
    "MCP_INDICES",
    "NUM_KEYPOINTS",
    "OPENPOSE_KEYPOINT_NAMES",
    "PINKY_MCP",
    "WRIST",
    "canonicalize",
    "mano_to_openpose",
    "palm_frame",
]

NUM_KEYPOINTS = 21

_FINGERS = ("index", "middle", "ring", "pinky")

#: OpenPose hand order (WiLoR, manopth): wrist, then thumb, index, middle, ring, pinky, each base to tip.
OPENPOSE_KEYPOINT_NAMES: tuple[str, ...] = (
    ("wrist",)
    + ("thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip")
    + tuple(f"{f}_{j}" for f in _FINGERS for j in ("mcp", "pip", "dip", "tip"))
)

WRIST = 0
INDEX_MCP = 5
PINKY_MCP = 17
#: MCP joints of index, middle, ring, pinky (the set M of eq. 15).
MCP_INDICES: tuple[int, ...] = (5, 9, 13, 17)
#: Fingertips of thumb, index, middle, ring, pinky.
FINGERTIP_INDICES: tuple[int, ...] = (4, 8, 12, 16, 20)

#: MANO's native order: 16 kinematic joints (wrist; index, middle, pinky, ring, thumb — three joints each, base
#: first), then the five vertex-based tips in the order thumb, index, middle, ring, pinky.
MANO_KEYPOINT_NAMES: tuple[str, ...] = (
    ("wrist",)
    + tuple(f"{f}_{j}" for f in ("index", "middle", "pinky", "ring") for j in ("mcp", "pip", "dip"))
    + ("thumb_cmc", "thumb_mcp", "thumb_ip")
    + tuple(f"{f}_tip" for f in ("thumb", "index", "middle", "ring", "pinky"))
)

#: MANO vertex ids of the fingertips (thumb, index, middle, ring, pinky) as manopth appends them.
MANO_TIP_VERTEX_IDS: tuple[int, ...] = (745, 317, 444, 556, 673)

#: ``openpose = mano21[..., MANO_TO_OPENPOSE, :]``.
MANO_TO_OPENPOSE: tuple[int, ...] = (
    0,
    13, 14, 15, 16,  # thumb: cmc, mcp, ip (MANO joints 13-15), tip (16)
    1, 2, 3, 17,  # index
    4, 5, 6, 18,  # middle
    10, 11, 12, 19,  # ring
    7, 8, 9, 20,  # pinky
)  # fmt: skip

#: The fixed axis-convention transform applied after eq. 16 (App. A-a: "followed by a fixed axis-convention
#: transformation shared across datasets"), one constant for every hand of every dataset; identity by default, so the
#: canonical axes are eq. 16's own. In those axes, for both hands, fingers point along +y (wrist -> MCP mean) and the
#: thumb side is +x (pinky MCP -> index MCP). z = x̃ × ỹ is the palm normal for a right hand and the back-of-hand
#: normal for a left one: the palm faces +z for a right hand and -z for a left hand. Check with a right hand lying
#: palm down on a table, fingers along world +y, thumb towards world -x: x̃ = -x_w, ỹ = +y_w, so
#: z = (-x_w) × y_w = -z_w, i.e. into the table, the way the palm faces. Mirror it into a left hand (thumb towards
#: +x_w): x̃ = +x_w, z = +z_w, away from the table while the palm still faces down. Mirroring a hand thus flips only
#: the canonical z coordinate (tests/geometry/test_hand.py checks both). The tensor is float32 on the CPU;
#: ``canonicalize`` moves it to the points' device and dtype. Do not modify it in place; pass another
#: ``convention`` instead.
AXIS_CONVENTION: torch.Tensor = torch.eye(3, dtype=torch.float32)


def mano_to_openpose(kp):
    """Reorder MANO-native keypoints into OpenPose order.

    Args:
        kp: (..., 21, D) tensor or ndarray in ``MANO_KEYPOINT_NAMES`` order.

    Returns:
        (..., 21, D) in ``OPENPOSE_KEYPOINT_NAMES`` order, same type.
    """
    if kp.ndim < 2 or kp.shape[-2] != NUM_KEYPOINTS:
        raise ValueError(f"mano_to_openpose: expected keypoints of shape (..., 21, D), got {tuple(kp.shape)}")
    return kp[..., list(MANO_TO_OPENPOSE), :]


def _check_keypoints(keypoints: torch.Tensor, name: str = "keypoints") -> None:
    if not isinstance(keypoints, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(keypoints).__name__}")
    if keypoints.ndim < 2 or keypoints.shape[-2:] != (NUM_KEYPOINTS, 3):
        raise ValueError(f"{name} must have shape (..., 21, 3) in OpenPose order, got {tuple(keypoints.shape)}")
    if not keypoints.is_floating_point():
        raise ValueError(f"{name} must be floating point, got {keypoints.dtype}")


def _safe_normalize(v: torch.Tensor, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``v / |v|`` and ``|v| >= eps``, without NaN values or NaN gradients where ``|v| < eps``.

    The squared norm is guarded before the square root, so neither sqrt(0) nor 0/0 appears in the graph: where the
    vector is too short both the value and its gradient are those of ``v / 1`` masked away by the caller.
    """
    sq = (v * v).sum(dim=-1, keepdim=True)
    ok = (sq >= eps * eps) & torch.isfinite(sq)
    norm = torch.sqrt(torch.where(ok, sq, torch.ones_like(sq)))
    return v / norm, ok.squeeze(-1)


def palm_frame(
    keypoints: torch.Tensor, eps: float = 1e-6
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The palm-aligned frame of eq. 15-16.

    Args:
        keypoints: (..., 21, 3) float, OpenPose order (wrist 0; MCPs index 5, middle 9, ring 13, pinky 17).
        eps: degeneracy threshold on the norm of every vector before normalisation: k̄ - w and k_idx - k_pky (a
            length, in the keypoints' unit) and x̃ × ỹ (the sine of the angle between two unit vectors).

    Returns:
        R: (..., 3, 3), columns x, y, z of eq. 16 in world coordinates (world = R @ local + origin).
        origin: (..., 3), the wrist.
        valid: (..., ) bool. False for non-finite keypoints (NaN/inf anywhere in the 21) or a degenerate hand
            (coincident or collinear wrist/MCPs); then R is the identity and origin is 0. Never NaN, and the
            gradient with respect to ``keypoints`` is finite (zero for invalid hands).
    """
    _check_keypoints(keypoints)
    finite = torch.isfinite(keypoints).all(dim=-1).all(dim=-1)
    # Zero non-finite input before any arithmetic so that no inf/NaN reaches the graph (where() alone would still
    # back-propagate 0 * inf = NaN).
    kp = torch.where(torch.isfinite(keypoints), keypoints, torch.zeros_like(keypoints))

    wrist = kp[..., WRIST, :]
    k_bar = kp[..., list(MCP_INDICES), :].mean(dim=-2)  # eq. 15
    y_t, ok1 = _safe_normalize(k_bar - wrist, eps)
    x_t, ok2 = _safe_normalize(kp[..., INDEX_MCP, :] - kp[..., PINKY_MCP, :], eps)
    z, ok3 = _safe_normalize(torch.linalg.cross(x_t, y_t, dim=-1), eps)
    x, ok4 = _safe_normalize(torch.linalg.cross(y_t, z, dim=-1), eps)
    y, ok5 = _safe_normalize(torch.linalg.cross(z, x, dim=-1), eps)
    valid = finite & ok1 & ok2 & ok3 & ok4 & ok5

    R = torch.stack((x, y, z), dim=-1)
    eye = torch.eye(3, dtype=kp.dtype, device=kp.device).expand_as(R)
    R = torch.where(valid[..., None, None], R, eye)
    origin = torch.where(valid[..., None], wrist, torch.zeros_like(wrist))
    return R, origin, valid


def canonicalize(
    points: torch.Tensor,
    keypoints: torch.Tensor,
    convention: torch.Tensor = AXIS_CONVENTION,
    *,
    eps: float = 1e-6,
    return_valid: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Express points in the hand's canonical frame: ``local = C R^T (p - w)`` (App. A-a).

    Args:
        points: (..., N, 3) float, world coordinates (mesh vertices, sampled points, or the keypoints themselves:
            ``canonicalize(kp, kp)``). Leading dims broadcast against those of ``keypoints``.
        keypoints: (..., 21, 3) float, OpenPose order, same frame as ``points``.
        convention: (3, 3) (or broadcastable (..., 3, 3)) axis convention ``C`` applied after eq. 16; see
            ``AXIS_CONVENTION``.
        eps: degeneracy threshold, see ``palm_frame``.
        return_valid: also return the validity mask.

    Returns:
        local: (..., N, 3) in ``points``' dtype; all zeros for invalid hands (App. A-c), never NaN.
        valid: (...,) bool, only if ``return_valid``: ``palm_frame``'s validity, and False too where any of the
            hand's points is non-finite.
    """
    if not isinstance(points, torch.Tensor):
        raise TypeError(f"points must be a torch.Tensor, got {type(points).__name__}")
    if points.ndim < 2 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., N, 3), got {tuple(points.shape)}")
    convention = torch.as_tensor(convention)
    if convention.ndim < 2 or convention.shape[-2:] != (3, 3):
        raise ValueError(f"convention must have shape (3, 3), got {tuple(convention.shape)}")
    convention = convention.to(device=points.device, dtype=points.dtype)

    R, origin, valid = palm_frame(keypoints.to(points.dtype), eps=eps)
    # A hand with a non-finite point is invalid as a whole rather than silently patched. (NaN and inf survive the
    # sum, so one reduction checks every coordinate.)
    valid = valid & torch.isfinite(points.sum(dim=(-1, -2)))
    # Row-vector form of C R^T (p - w): (p - w)^T R C^T. Non-finite entries are zeroed first so that no inf/NaN
    # reaches the graph (masking the result alone would still back-propagate 0 * NaN into R).
    d = torch.nan_to_num(points, nan=0.0, posinf=0.0, neginf=0.0) - origin[..., None, :]
    local = d @ (R @ convention.transpose(-1, -2))
    local = torch.where(valid[..., None, None], local, 0.0)
    if return_valid:
        return local, valid
    return local
