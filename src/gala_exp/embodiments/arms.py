"""Wrist poses by forward kinematics of the arm that carries a hand, where the state records arm joints but no
wrist pose (GR-1's arms, the Panda arm under the Panda gripper and under DROID's Robotiq).

An arm model is robosuite's robot with the embodiment's hand attached by robosuite's own composition
(``Robot.add_gripper``), the same models the mini corpus renders its arms with (``data.mini.scenes``). Its
:class:`WristChain` is the chain of bodies from the robot's base body to the hand's root body (the registry's
root frame of the hand, ``EndEffector.root_link`` with robosuite's prefix), read once from the compiled MuJoCo model
(body offsets, joint axes and pivots, reference positions); FK itself is a batched torch product of those
transforms, MuJoCo's rule for hinge and slide joints (a hinge rotates about its pivot by ``q - qpos0``). It is
checked against MuJoCo's own ``mj_kinematics`` of the mini corpus scenes in ``tests/embodiments/test_arms.py``.

The pose is in the robot's base frame; the hand-motion variant only uses the relative pose of two frames of one
episode, ``T_start^-1 T_goal``, which no fixed base pose changes. *Reading*: joints the state does not record are
held at the model's reference pose (GR1ArmsOnly has no waist joint on the path to a hand: GR00T's waist values are
not used).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import torch

__all__ = ["WristChain", "gr1_arm_xml", "panda_arm_xml"]


class WristChain:
    """Batched FK of one wrist body relative to a base body of an MJCF model.

    Args:
        xml: MJCF text (absolute asset paths, as robosuite's ``get_xml()`` writes them).
        base: the body whose frame the pose is expressed in.
        wrist: the body whose pose is computed.
        joints: the movable joints on the path from ``base`` to ``wrist``, in the order of ``q``'s columns. Every
            hinge/slide joint on the path must be listed (no joint is silently frozen).

    Raises:
        KeyError: an unknown body or joint, or ``wrist`` not below ``base``.
        ValueError: a path joint missing from ``joints`` (or a listed one off the path), or a ball/free joint.
    """

    def __init__(self, xml: str, base: str, wrist: str, joints: Sequence[str]) -> None:
        import mujoco

        m = mujoco.MjModel.from_xml_string(xml)
        names = [m.body(i).name for i in range(m.nbody)]
        for b in (base, wrist):
            if b not in names:
                raise KeyError(f"WristChain: no body {b!r} in the model; bodies: {[n for n in names if n]}")
        base_id, b = names.index(base), names.index(wrist)
        path = []
        while b != base_id:
            if b == 0:
                raise KeyError(f"WristChain: body {wrist!r} is not below {base!r}")
            path.append(b)
            b = int(m.body_parentid[b])
        path.reverse()
        self.base, self.wrist, self.joint_names = base, wrist, list(joints)
        # one step per body: its offset, then its joints in order (kind, axis, pivot, reference, column of q)
        self._steps: list[tuple[np.ndarray, list[tuple[str, np.ndarray, np.ndarray, float, int]]]] = []
        on_path = []
        for b in path:
            offset = np.eye(4)
            offset[:3, :3] = _quat_matrix(m.body_quat[b])
            offset[:3, 3] = m.body_pos[b]
            js = []
            for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
                jname = m.joint(j).name
                jt = int(m.jnt_type[j])
                if jt not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                    raise ValueError(f"WristChain: joint {jname!r} on the path {base!r} -> {wrist!r} is a ball or "
                                     "free joint; only hinge and slide joints are supported")
                on_path.append(jname)
                if jname not in self.joint_names:
                    raise ValueError(f"WristChain: joint {jname!r} moves {wrist!r} but is not among the state's "
                                     f"arm joints {self.joint_names}")
                kind = "hinge" if jt == mujoco.mjtJoint.mjJNT_HINGE else "slide"
                js.append((kind, np.array(m.jnt_axis[j], dtype=np.float64), np.array(m.jnt_pos[j], dtype=np.float64),
                           float(m.qpos0[m.jnt_qposadr[j]]), self.joint_names.index(jname)))
            self._steps.append((offset, js))
        extra = [n for n in self.joint_names if n not in on_path]
        if extra:
            raise ValueError(f"WristChain: joints {extra} are not on the path {base!r} -> {wrist!r} "
                             f"(path joints: {on_path})")

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """q (B, J) joint positions in ``joint_names`` order (rad, m) -> (B, 4, 4) pose of ``wrist`` in ``base``
        (float64 on q's device)."""
        if not isinstance(q, torch.Tensor) or q.ndim != 2 or q.shape[1] != self.num_joints:
            raise ValueError(f"WristChain({self.wrist}): q must be (B, {self.num_joints}) in the order "
                             f"{self.joint_names}, got {tuple(getattr(q, 'shape', ()))}")
        q = q.to(torch.float64)
        B = q.shape[0]
        T = torch.eye(4, dtype=torch.float64, device=q.device).expand(B, 4, 4)
        for offset, js in self._steps:
            T = T @ torch.as_tensor(offset, device=q.device)
            for kind, axis, pivot, ref, col in js:
                a = torch.as_tensor(axis, device=q.device)
                x = q[:, col] - ref
                M = torch.eye(4, dtype=torch.float64, device=q.device).repeat(B, 1, 1)
                if kind == "hinge":
                    R = _axis_angle(a, x)
                    p = torch.as_tensor(pivot, device=q.device)
                    M[:, :3, :3] = R
                    M[:, :3, 3] = p - R @ p  # rotate about the pivot: T(p) R T(-p)
                else:
                    M[:, :3, 3] = x[:, None] * a
                T = T @ M
        return T


def _quat_matrix(q) -> np.ndarray:
    w, x, y, z = (float(v) for v in q)
    n = w * w + x * x + y * y + z * z
    w, x, y, z = (v / np.sqrt(n) for v in (w, x, y, z))
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _axis_angle(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    """Rodrigues: (3,) unit axis, (B,) angles -> (B, 3, 3)."""
    a = axis / axis.norm()
    K = torch.zeros(3, 3, dtype=a.dtype, device=a.device)
    K[0, 1], K[0, 2], K[1, 0], K[1, 2], K[2, 0], K[2, 1] = -a[2], a[1], a[2], -a[0], -a[1], a[0]
    s, c = torch.sin(angle)[:, None, None], torch.cos(angle)[:, None, None]
    eye = torch.eye(3, dtype=a.dtype, device=a.device)
    return eye + s * K + (1 - c) * (K @ K)


def _quiet_robosuite() -> None:
    logging.getLogger("robosuite_logs").setLevel(logging.ERROR)
    import robosuite  # noqa: F401

    for name in ("robosuite_logs", "robosuite"):
        logging.getLogger(name).setLevel(logging.ERROR)


def panda_arm_xml(gripper: str) -> tuple[str, str]:
    """(MJCF text, wrist body) of robosuite's Panda with ``gripper`` ("robotiq85" | "panda") attached as the mini
    corpus composes it; the wrist body is the gripper's root body."""
    _quiet_robosuite()
    from robosuite.models.robots import Panda

    if gripper == "robotiq85":
        from robosuite.models.grippers.robotiq_85_gripper import Robotiq85GripperBase as Gripper
    elif gripper == "panda":
        from robosuite.models.grippers import PandaGripper as Gripper
    else:
        raise ValueError(f"panda_arm_xml: gripper must be 'robotiq85' or 'panda', got {gripper!r}")
    robot, hand = Panda(), Gripper()
    robot.add_gripper(hand)
    return robot.get_xml(), hand.root_body


def gr1_arm_xml() -> tuple[str, dict[str, str]]:
    """(MJCF text, {side: wrist body}) of robosuite's GR1ArmsOnly with both Fourier hands, as the mini corpus
    composes it (right hand ``idn=0``, left ``idn=1``)."""
    _quiet_robosuite()
    from robosuite.models.grippers import FourierLeftHand, FourierRightHand
    from robosuite.models.robots import GR1ArmsOnly

    robot = GR1ArmsOnly()
    hands = {"right": FourierRightHand(idn=0), "left": FourierLeftHand(idn=1)}
    for side, hand in hands.items():
        robot.add_gripper(hand, arm_name=robot.eef_name[side])
    return robot.get_xml(), {side: hand.root_body for side, hand in hands.items()}
