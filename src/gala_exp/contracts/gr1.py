"""The GR-1 layout: one home for every reader and writer of GR-1 states and actions (docs/design.md §5).

GR00T's ``gr1`` modality / RoboCasa-GR1 tabletop ``meta/modality.json``
(``tests/artifacts/reference/gr1_tabletop_v2.0_meta/modality.json``)::

    44-d state / action          [0:7] left_arm   [7:13] left_hand   [13:19] left_leg    [19:22] neck
                                 [22:29] right_arm [29:35] right_hand [35:41] right_leg  [41:44] waist
    body parts (modality order)  left_arm 7, right_arm 7, left_hand 6, right_hand 6, waist 3   (29 values)
    released key order           right_arm, right_hand, left_arm, left_hand, waist  (the authors' stage-2 state and
                                 action vectors: docs/design.md §10)

Hands are the six actuated joint angles (rad); arms follow :data:`ARM_JOINTS`. Standard library only.
"""

from __future__ import annotations

__all__ = ["ARM_JOINTS", "BODY_PARTS", "ENV_STATE_KEY", "RELEASED_KEYS", "RELEASED_ORDER", "STATE_44_GROUPS",
           "part_dims"]

#: the privileged per-frame environment state column of the embedded demonstrations (LeRobot's
#: ``observation.environment_state``, as its PushT datasets carry; not part of RoboCasa's data)
ENV_STATE_KEY = "observation.environment_state"

#: The groups of the 44-d state and action, (start, end).
STATE_44_GROUPS: dict[str, tuple[int, int]] = {
    "left_arm": (0, 7), "left_hand": (7, 13), "left_leg": (13, 19), "neck": (19, 22),
    "right_arm": (22, 29), "right_hand": (29, 35), "right_leg": (35, 41), "waist": (41, 44)}
#: The body parts a GR-1 policy observes and commands, in GR00T's gr1 modality order -> dimension.
BODY_PARTS: dict[str, int] = {p: STATE_44_GROUPS[p][1] - STATE_44_GROUPS[p][0]
                              for p in ("left_arm", "right_arm", "left_hand", "right_hand", "waist")}
#: The released stage-2 pipeline's key order of the state and action vectors.
RELEASED_ORDER: tuple[str, ...] = ("right_arm", "right_hand", "left_arm", "left_hand", "waist")
#: ``[(key, dim)]`` in :data:`RELEASED_ORDER`: what the stage-2 processors take as ``keys``.
RELEASED_KEYS: tuple[tuple[str, int], ...] = tuple((p, BODY_PARTS[p]) for p in RELEASED_ORDER)
#: GR00T's arm joint order (robosuite's names without the ``robot0_{l,r}_`` prefix): 7 values per arm (rad).
ARM_JOINTS: tuple[str, ...] = ("shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow_pitch", "wrist_yaw",
                               "wrist_roll", "wrist_pitch")


def part_dims(parts=RELEASED_ORDER) -> list[tuple[str, int]]:
    """``[(part, dim)]`` of the given body parts (default: the released order)."""
    return [(p, BODY_PARTS[p]) for p in parts]
