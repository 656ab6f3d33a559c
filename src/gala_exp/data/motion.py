"""The motion probe's target (App. B; docs/design.md §9) and the wrist poses it is built from.

    y = [dp (3) | dr (3) | dq_finger (12)]  (18,)        motion_mask (3,) = [pos, rot, finger] block validity
                                                         motion_dim_mask (18,) = per-dimension validity

- ``dp = R_t^T (p_{t+k} - p_t)`` (metres) and ``dr = log(R_t^T R_{t+k})`` (rotation vector, rad): the wrist's motion
  in the start wrist frame (*reading*, docs/design.md §9). Only a *full-pose* source has them: one whose state records
  the wrist pose (``Embodiment.has_wrist_pose(state_dim)``; the pose itself is ``Embodiment.wrist_pose(state)``).
- ``dq_finger = q_{t+k} - q_t`` over the embodiment-native joint vectors (``Embodiment.native``), up to 12 dims:
  a full-pose source gives its motion hand's joints (inspire: the 12 finger joints); a source with only native
  annotations gives every hand's native values, left then right (gr1_fourier: 6 + 6 actuated values, robotiq: the
  gripper position), and supervises this block only. Unused finger dims are zero and false in
  ``motion_dim_mask`` (an addition to the docs/design.md §3 contract: the finger block of a 1-d gripper has 11 padded
  dims).
- Humans: no target (all masks false) — unless the source names a ground-truth pose file (``motion_truth``, the
  mini corpus's ``meta/procedural_hand_pose.npz``: a renderer's, which no reconstructor has): then
  :func:`human_motion_target` gives the right hand's wrist motion and the 12 joint angles of
  :data:`HUMAN_FINGER_JOINTS` (*reading*: the procedural hand's thumb CMC flexion/abduction, MCP and IP, and per
  finger MCP flexion and PIP — the Inspire hand's 12-joint layout, 4 thumb + 2 per finger; the four abductions and
  four DIPs are left out). It is what measures stage 1 on reconstructed instead of true hands: the target stays the
  truth, only the hands the model reads change.

*Reading*: a bimanual full-pose state supervises one hand, the right one (the paper's probe embodiment, XHand, is a
single right hand).
"""

from __future__ import annotations

import torch

from gala_exp.batch import SIDES
from gala_exp.geometry.rotations import matrix_to_rotvec

__all__ = [
    "FINGER_DIMS",
    "HUMAN_FINGER_JOINTS",
    "HUMAN_FINGER_UNITS",
    "MOTION_DIM",
    "MOTION_SIDE",
    "finger_slot_units",
    "human_motion_target",
    "motion_target",
]

MOTION_DIM = 18
FINGER_DIMS = 12
#: The hand whose wrist a bimanual full-pose state supervises.
MOTION_SIDE = "right"
#: The finger block of a human target (module docstring): 12 of the procedural hand's 20 joints, in this order.
HUMAN_FINGER_JOINTS: tuple[str, ...] = (
    "thumb_cmc_flex", "thumb_cmc_abd", "thumb_mcp", "thumb_ip",
    "index_mcp_flex", "index_pip", "middle_mcp_flex", "middle_pip",
    "ring_mcp_flex", "ring_pip", "pinky_mcp_flex", "pinky_pip",
)
#: ... each a hinge angle
HUMAN_FINGER_UNITS: tuple[str, ...] = ("rad",) * len(HUMAN_FINGER_JOINTS)


def finger_slot_units(native_units, num_hands: int = len(SIDES)) -> tuple[str | None, ...]:
    """The unit of each of the 12 finger slots of an embodiment's targets, from its ``Embodiment.native_units``.

    :func:`motion_target` fills the finger block with whole native vectors, one hand's (full pose) or every hand's,
    left then right (native only), so slot ``j`` holds native dimension ``j mod native_dim`` of some hand; slots past
    ``num_hands`` hands' worth (``len(Embodiment.sides)``) never hold a value (None), nor does any slot of an
    embodiment without native dims (humans). ``("opening",)``, 1 hand (robotiq) -> ``("opening", None, ..., None)``.
    """
    units = tuple(str(u) for u in native_units)
    n = len(units)
    return tuple(units[j % n] if n and j < int(num_hands) * n else None for j in range(FINGER_DIMS))

def motion_target(
    native_t: dict[str, torch.Tensor],
    native_g: dict[str, torch.Tensor],
    pose_t: dict[str, tuple[torch.Tensor, torch.Tensor]] | None = None,
    pose_g: dict[str, tuple[torch.Tensor, torch.Tensor]] | None = None,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Targets of a batch of pairs of one source.

    Args:
        native_t, native_g: {side: (B, Jn)} native joint vectors at the start and the goal (empty for humans).
        pose_t, pose_g: {side: (R (B, 3, 3), p (B, 3))} wrist poses, or None for a source without them.

    Returns:
        target: (B, 18) float32, zeros where invalid.
        block_mask: (B, 3) bool [pos, rot, finger].
        dim_mask: (B, 18) bool.

    Raises:
        ValueError: more finger dims than 12.
    """
    B = next(iter(native_t.values())).shape[0] if native_t else (
        next(iter(pose_t.values()))[1].shape[0] if pose_t else 0)
    target = torch.zeros(B, MOTION_DIM, dtype=torch.float32)
    dim_mask = torch.zeros(B, MOTION_DIM, dtype=torch.bool)
    if pose_t:
        side = MOTION_SIDE if MOTION_SIDE in pose_t else next(iter(pose_t))
        (R_t, p_t), (R_g, p_g) = pose_t[side], pose_g[side]
        R_t, p_t, R_g, p_g = (x.double() for x in (R_t, p_t, R_g, p_g))
        dp = (R_t.transpose(-1, -2) @ (p_g - p_t)[..., None]).squeeze(-1)
        dr = matrix_to_rotvec(R_t.transpose(-1, -2) @ R_g)
        target[:, 0:3], target[:, 3:6] = dp.float(), dr.float()
        dim_mask[:, 0:6] = True
        sides = [side] if side in native_t else []
    else:
        sides = [s for s in SIDES if s in native_t]
    if sides:
        dq = torch.cat([(native_g[s] - native_t[s]).float() for s in sides], dim=-1)
        if dq.shape[-1] > FINGER_DIMS:
            raise ValueError(f"motion target: {dq.shape[-1]} finger dims from hands {sides}, at most {FINGER_DIMS}")
        target[:, 6:6 + dq.shape[-1]] = dq
        dim_mask[:, 6:6 + dq.shape[-1]] = True
    # a non-finite recording invalidates its block rather than poisoning the loss with NaN
    finite = torch.isfinite(target)
    blocks = [slice(0, 3), slice(3, 6), slice(6, 18)]
    for b in blocks:
        bad = ~(finite[:, b] | ~dim_mask[:, b]).all(dim=-1)
        dim_mask[bad, b] = False
    target = torch.where(dim_mask, target, torch.zeros_like(target))
    block_mask = torch.stack([dim_mask[:, b].any(dim=-1) for b in blocks], dim=-1)
    return target, block_mask, dim_mask


def human_motion_target(joints_t: torch.Tensor, joints_g: torch.Tensor, pose_t: torch.Tensor, pose_g: torch.Tensor,
                        joint_names) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """:func:`motion_target` of human pairs from their true hand poses (module docstring): the right hand's
    ``joints`` (B, J) named ``joint_names`` (the procedural hand's ``JOINT_NAMES``) and wrist ``pose`` (B, 7)
    ``[x, y, z, qw, qx, qy, qz]`` (any common frame: dp and dr are relative to the start wrist), at the start and the
    goal. Raises a ValueError naming the joints the names lack."""
    from gala_exp.geometry.rotations import quaternion_to_matrix

    names = list(joint_names)
    missing = [j for j in HUMAN_FINGER_JOINTS if j not in names]
    if missing:
        raise ValueError(f"human motion target: the pose's joints {names} lack {missing}")
    idx = torch.tensor([names.index(j) for j in HUMAN_FINGER_JOINTS])

    def pose(p):
        p = torch.as_tensor(p, dtype=torch.float64)
        return quaternion_to_matrix(p[:, 3:7]), p[:, :3]

    q_t, q_g = (torch.as_tensor(q, dtype=torch.float64)[:, idx] for q in (joints_t, joints_g))
    return motion_target({MOTION_SIDE: q_t}, {MOTION_SIDE: q_g}, {MOTION_SIDE: pose(pose_t)},
                         {MOTION_SIDE: pose(pose_g)})
