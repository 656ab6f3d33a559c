"""The K = 11 hand keypoint slots of the batch contract (docs/design.md §3, the hand-motion variant), one layout for
every embodiment, so METIS-style models see the same interface everywhere::

    slot  0 wrist | 1 thumb_cmc  2 index_mcp  3 middle_mcp  4 ring_mcp  5 pinky_mcp
                  | 6 thumb_tip  7 index_tip  8 middle_tip  9 ring_tip  10 pinky_tip

Humans: OpenPose indices ``HUMAN_KEYPOINT_INDICES = (0, 1, 5, 9, 13, 17, 4, 8, 12, 16, 20)`` of the sidecar's 21
keypoints (the thumb's MCP-level slot is its CMC joint, the base of the thumb as the other four slots are the bases
of their fingers).

Robots (*reading*: App. A has no robot keypoints; this is our documented choice). Each embodiment module declares
its hands' slots (``Embodiment.keypoint_spec``); each slot is one of

- ``("root",)``        the end effector's root origin (the robot's "wrist"),
- ``("origin", link)`` the origin of a link frame: for robosuite's hands a finger's joint sits at its link origin,
  so the proximal link's origin is its MCP joint (the same points ``registry.hand_rotation`` builds eq. 16 from),
- ``("tip", link)``    the vertex of the link's mesh farthest from the link origin — on a distal phalanx, the
  fingertip; on a gripper jaw, the jaw tip (a fixed point of the link, found once from the model's mesh),
- ``None``             no such point: the slot is masked (``keypoints_slot_mask``) and zero.

Grippers fill the two fingertip slots their jaws stand for: robosuite's "left" jaw is canonical +x, the thumb side
(``embodiments.registry``), so it takes ``thumb_tip`` and the other jaw ``index_tip`` (:func:`gripper_slots`).
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = [
    "HUMAN_KEYPOINT_INDICES",
    "KEYPOINT_SLOTS",
    "NUM_KEYPOINT_SLOTS",
    "SLOT_KINDS",
    "Slot",
    "check_slots",
    "dexterous_slots",
    "gripper_slots",
]

KEYPOINT_SLOTS: tuple[str, ...] = (
    "wrist", "thumb_cmc", "index_mcp", "middle_mcp", "ring_mcp", "pinky_mcp",
    "thumb_tip", "index_tip", "middle_tip", "ring_tip", "pinky_tip",
)
NUM_KEYPOINT_SLOTS = len(KEYPOINT_SLOTS)
#: OpenPose hand indices of the slots (wrist, thumb CMC + 4 MCPs, 5 fingertips).
HUMAN_KEYPOINT_INDICES: tuple[int, ...] = (0, 1, 5, 9, 13, 17, 4, 8, 12, 16, 20)
SLOT_KINDS: tuple[str, ...] = ("root", "origin", "tip")

Slot = tuple | None


def dexterous_slots(thumb_base: str, mcps: Sequence[str], thumb_tip: str, tips: Sequence[str]) -> list[Slot]:
    """The 11 slots of a five-fingered hand: root, the thumb base and the 4 MCP links (their origins), then the
    thumb's and the 4 fingers' last links (their tips); ``mcps`` and ``tips`` in index, middle, ring, pinky order."""
    if len(mcps) != 4 or len(tips) != 4:
        raise ValueError(f"dexterous_slots: 4 MCP and 4 tip links (index, middle, ring, pinky), got {list(mcps)}, "
                         f"{list(tips)}")
    return ([("root",), ("origin", thumb_base)] + [("origin", m) for m in mcps]
            + [("tip", thumb_tip)] + [("tip", t) for t in tips])


def gripper_slots(left_tip: str, right_tip: str) -> list[Slot]:
    """The 11 slots of a parallel gripper: root, the left jaw's tip as ``thumb_tip``, the right's as ``index_tip``."""
    return [("root",), None, None, None, None, None, ("tip", left_tip), ("tip", right_tip), None, None, None]


def check_slots(where: str, spec: Sequence[Slot], link_names: Sequence[str]) -> list[Slot]:
    """``spec`` as a list after checking it has 11 well-formed slots naming links of ``link_names``.

    Raises:
        ValueError: a wrong slot count or an unknown slot kind.
        KeyError: a slot naming a link the model lacks.
    """
    spec = list(spec)
    if len(spec) != NUM_KEYPOINT_SLOTS:
        raise ValueError(f"{where}: a keypoint spec has {NUM_KEYPOINT_SLOTS} slots {KEYPOINT_SLOTS}, got {len(spec)}")
    for slot in spec:
        if slot is not None and (not slot or slot[0] not in SLOT_KINDS or len(slot) != (1 if slot[0] == "root" else 2)):
            raise ValueError(f"{where}: unknown keypoint slot {slot!r} (expected ('root',), ('origin', link), "
                             f"('tip', link) or None)")
    missing = [s[1] for s in spec if s is not None and s[0] != "root" and s[1] not in link_names]
    if missing:
        raise KeyError(f"{where} keypoints name links {missing} the model lacks; links: {list(link_names)}")
    return spec
