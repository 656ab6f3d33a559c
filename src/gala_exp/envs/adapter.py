"""GR00T / RoboCasa GR-1 actions and states <-> robosuite's GR1FixedLowerBody (BASIC controller, absolute joints).

::

    action dict (radians, absolute targets)          robosuite action vector (32,)
      action.right_arm  (7,) ------------------------> [0:7]    right arm JOINT_POSITION targets
      action.left_arm   (7,) ------------------------> [7:14]   left arm
      action.waist      (3,) ------------------------> [14:17]  torso: waist yaw, pitch, roll
      (head_target, fixed)   ------------------------> [17:20]  head: yaw, roll, pitch (held still)
      action.right_hand (6,) -- rad -> [-1, 1] ------> [20:26]  right Fourier hand, spread over 11 actuators
      action.left_hand  (6,) -- rad -> [-1, 1] ------> [26:32]  left Fourier hand

The layout is read from robosuite itself (the composite controller's ``_action_split_indexes`` and its part
controllers' joint names, checked against GR00T's joint order: shoulder pitch, roll, yaw, elbow pitch, wrist yaw,
roll, pitch; waist yaw, pitch, roll), never assumed.

Hands: six values per hand, ``[pinky, ring, middle, index, thumb bend, thumb rotation]`` (the order of
:mod:`gala_exp.embodiments.fourier` and of robosuite's actuator grouping; the gripper's own ``format_action`` gives
the value -> actuator map ``[0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5]``). Each value is the angle (rad) of its group's
driving joint: the proximal joint of each finger, ``thumb_proximal_pitch`` for the bend and
``thumb_proximal_yaw`` for the rotation. robosuite's grip controller maps a command c in [-1, 1] onto each position
actuator as ``bias + weight * c`` with (bias, weight) the centre and half-width of that actuator's ``ctrlrange``,
so a driving joint's target angle is ``lo + (c + 1) / 2 * (hi - lo)`` with its own ctrlrange: this module inverts
that with the ranges read from the compiled MuJoCo model. The coupled joints (intermediate, thumb distal) follow
with their own ranges (e.g. ``intermediate = 1.74 / 1.57 * proximal``): *reading* — gr1_fourier's FK copies each
value onto its coupled joints unchanged, which differs from this by up to 0.17 rad at a closed fist.

Angles outside a driving joint's range cannot be commanded: they are clipped to [-1, 1] as robosuite would.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from gala_exp.contracts.gr1 import ARM_JOINTS, STATE_44_GROUPS
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS

__all__ = ["ARM_JOINTS", "HAND_DRIVING_JOINTS", "WAIST_JOINTS", "GR1Adapter", "state_44"]

WAIST_JOINTS = ("waist_yaw", "waist_pitch", "waist_roll")
#: the joint whose angle each of the six hand values is (module docstring)
HAND_DRIVING_JOINTS = ("pinky_proximal", "ring_proximal", "middle_proximal", "index_proximal",
                       "thumb_proximal_pitch", "thumb_proximal_yaw")
#: robosuite composite-controller part -> our part
_PART_OF = {"right": "right_arm", "left": "left_arm", "torso": "waist", "head": "head",
            "right_gripper": "right_hand", "left_gripper": "left_hand"}
_SIDE = {"right": ("r", "R"), "left": ("l", "L")}

#: RoboCasa's 44-d state layout (gala_exp.contracts.gr1)
STATE_44 = STATE_44_GROUPS


def state_44(obs: Mapping[str, np.ndarray], *, prefix: str = "state.", neck=None, legs=None) -> np.ndarray:
    """The five parts of an observation (``state.left_arm`` ...) written into RoboCasa's 44-d state layout (float64).

    The legs and neck are not simulated (GR1FixedLowerBody; the head is held still): zeros, or ``neck`` (3,) /
    ``legs`` (6,) given — the held head target, for instance. Raises ValueError naming a missing or misshapen part.
    """
    out = np.zeros(44, np.float64)
    for part, d in GR1_BODY_PARTS.items():
        key = prefix + part
        if key not in obs:
            raise ValueError(f"state_44: missing {key!r} (have {sorted(obs)})")
        v = np.asarray(obs[key], np.float64)
        if v.shape != (d,):
            raise ValueError(f"state_44: {key} must have shape ({d},), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"state_44: {key} is not finite: {v}")
        a, b = STATE_44[part]
        out[a:b] = v
    if neck is not None:
        out[19:22] = np.broadcast_to(np.asarray(neck, np.float64), (3,))
    if legs is not None:
        leg = np.broadcast_to(np.asarray(legs, np.float64), (6,))
        out[13:19] = leg
        out[35:41] = leg
    return out


class GR1Adapter:
    """Maps the GR00T action dict onto robosuite's action vector and reads the GR00T state from MuJoCo.

    Build it with :meth:`from_scene` (a robosuite GR1FixedLowerBody env); ``head_target`` (3,) is the head's fixed
    joint target (yaw, roll, pitch; rad).

    Attributes: ``slices`` (part -> slice of the 32-d vector), ``joint_names`` (part -> MuJoCo joint names, GR00T
    order; hands: the six driving joints), ``hand_range`` (side -> (lo (6,), hi (6,)) of the driving actuators'
    ctrlrange), ``limits`` (part -> (lo, hi) of what an action may ask: joint ranges, hand ctrlranges).
    """

    def __init__(self, model, split: Mapping[str, tuple[int, int]], joint_names: Mapping[str, list[str]],
                 hand_actuators: Mapping[str, list[str]], hand_groups: np.ndarray, head_target=(0.0, 0.0, 0.0)):
        import mujoco

        self.model = model
        self.slices = {part: slice(a, b) for part, (a, b) in split.items()}
        self.dim = max(b for _, b in split.values())
        self.head_target = np.broadcast_to(np.asarray(head_target, np.float64), (3,)).copy()
        self.joint_names = {p: list(v) for p, v in joint_names.items()}
        self.hand_range, self._hand_qadr = {}, {}
        hand_groups = np.asarray(hand_groups)
        for side in ("right", "left"):
            acts = list(hand_actuators[side])
            if len(acts) != len(hand_groups):
                raise ValueError(f"{side} hand: {len(acts)} actuators but a {len(hand_groups)}-entry value map")
            lo, hi, names = np.zeros(6), np.zeros(6), []
            for k, want in enumerate(HAND_DRIVING_JOINTS):
                group = [a for a, g in zip(acts, hand_groups) if g == k]
                joints = {a: mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[
                    mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a), 0]) for a in group}
                hit = [a for a, j in joints.items() if j.endswith(f"_{_SIDE[side][1]}_{want}_joint")]
                if len(hit) != 1:
                    raise ValueError(f"{side} hand value {k}: expected its driving joint {want!r} among the joints "
                                     f"of actuators {group} ({sorted(joints.values())})")
                aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, hit[0])
                lo[k], hi[k] = model.actuator_ctrlrange[aid]
                names.append(joints[hit[0]])
            self.hand_range[side] = (lo, hi)
            self.joint_names[f"{side}_hand"] = names
        self._qadr = {p: np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
                                   for j in names], np.int64) for p, names in self.joint_names.items()}
        self.limits = {}
        for part in GR1_BODY_PARTS:
            if part.endswith("_hand"):
                self.limits[part] = self.hand_range[part.removesuffix("_hand")]
            else:
                ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in self.joint_names[part]]
                self.limits[part] = (model.jnt_range[ids, 0].copy(), model.jnt_range[ids, 1].copy())

    @classmethod
    def from_scene(cls, scene, head_target=(0.0, 0.0, 0.0)) -> GR1Adapter:
        """Read the layout from a robosuite GR1 env (its composite controller and compiled model); checks that the
        arm and waist joints come in GR00T's order and that every action dimension is accounted for."""
        robot = scene.robots[0]
        cc = robot.composite_controller
        split, joints, acts = {}, {}, {}
        for name, (a, b) in cc._action_split_indexes.items():
            if name not in _PART_OF:
                raise ValueError(f"unexpected robosuite action part {name!r} (know {sorted(_PART_OF)})")
            split[_PART_OF[name]] = (a, b)
        covered = sorted(i for a, b in split.values() for i in range(a, b))
        if covered != list(range(scene.action_dim)):
            raise ValueError(f"the action parts {split} do not tile robosuite's {scene.action_dim}-d action")
        for side, (s, _) in _SIDE.items():
            want = [f"robot0_{s}_{j}" for j in ARM_JOINTS]
            got = list(cc.part_controllers[side].joint_names)
            if got != want:
                raise ValueError(f"{side} arm joints {got} are not GR00T's order {want}")
            joints[f"{side}_arm"] = got
            ids = robot._ref_joint_gripper_actuator_indexes[side]
            acts[side] = [scene.sim.model.actuator_id2name(i) for i in ids]
        want = [f"robot0_torso_{j}" for j in WAIST_JOINTS]
        if list(cc.part_controllers["torso"].joint_names) != want:
            raise ValueError(f"torso joints {cc.part_controllers['torso'].joint_names} are not {want}")
        joints["waist"] = want
        joints["head"] = list(cc.part_controllers["head"].joint_names)
        groups = np.asarray(robot.gripper["right"].format_action(np.arange(6)))
        if not np.array_equal(groups, robot.gripper["left"].format_action(np.arange(6))):
            raise ValueError("the two hands spread their six values differently")
        return cls(scene.sim.model._model, split, joints, acts, groups, head_target)

    # ------------------------------------------------------------------------------------------------ hands
    def hand_to_command(self, side: str, radians) -> np.ndarray:
        """Six driving-joint angles (rad) -> robosuite's six hand commands in [-1, 1] (clipped)."""
        lo, hi = self.hand_range[side]
        q = np.asarray(radians, np.float64)
        return np.clip(2.0 * (q - lo) / (hi - lo) - 1.0, -1.0, 1.0)

    def command_to_hand(self, side: str, command) -> np.ndarray:
        """robosuite's six hand commands in [-1, 1] -> the driving joints' target angles (rad)."""
        lo, hi = self.hand_range[side]
        c = np.clip(np.asarray(command, np.float64), -1.0, 1.0)
        return lo + (c + 1.0) / 2.0 * (hi - lo)

    # ------------------------------------------------------------------------------------------------ actions
    def to_vector(self, action: Mapping[str, np.ndarray]) -> np.ndarray:
        """``{"action.<part>": (d,)}`` for the five GR00T parts -> robosuite's (32,) action (float64).

        Raises ValueError naming the key for a missing, unknown, misshapen or non-finite part."""
        if not isinstance(action, Mapping):
            raise ValueError(f"the action must be a dict of action.<part> arrays, got {type(action).__name__}")
        unknown = sorted(set(action) - {f"action.{p}" for p in GR1_BODY_PARTS})
        if unknown:
            raise ValueError(f"unknown action keys {unknown}; expected action.{{{', '.join(GR1_BODY_PARTS)}}}")
        vec = np.zeros(self.dim, np.float64)
        for part, d in GR1_BODY_PARTS.items():
            key = f"action.{part}"
            if key not in action:
                raise ValueError(f"missing action key {key!r} (have {sorted(action)})")
            v = np.asarray(action[key], np.float64)
            if v.shape != (d,):
                raise ValueError(f"{key}: expected shape ({d},), got {v.shape}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"{key}: non-finite values {v}")
            if part.endswith("_hand"):
                v = self.hand_to_command(part.removesuffix("_hand"), v)
            vec[self.slices[part]] = v
        vec[self.slices["head"]] = self.head_target
        return vec

    def from_vector(self, vec) -> dict[str, np.ndarray]:
        """The inverse of :meth:`to_vector` (hands back in radians; the head dropped)."""
        vec = np.asarray(vec, np.float64)
        if vec.shape != (self.dim,):
            raise ValueError(f"expected a ({self.dim},) robosuite action, got {vec.shape}")
        out = {}
        for part in GR1_BODY_PARTS:
            v = vec[self.slices[part]]
            out[f"action.{part}"] = self.command_to_hand(part.removesuffix("_hand"), v) if part.endswith("_hand") else v.copy()
        return out

    # ------------------------------------------------------------------------------------------------ state
    def read_state(self, data) -> dict[str, np.ndarray]:
        """``{"state.<part>": (d,) float64}`` read by joint name from a MuJoCo ``MjData`` (hands: driving joints)."""
        return {f"state.{p}": np.array(data.qpos[self._qadr[p]], np.float64) for p in GR1_BODY_PARTS}

    def qpos_address(self, part: str) -> np.ndarray:
        """qpos addresses of a part's joints (GR00T order; hands: the six driving joints; also ``head``)."""
        return self._qadr[part].copy()
