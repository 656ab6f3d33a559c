"""Scripted experts for the embedded GR-1 tabletop suite: privileged state + inverse kinematics over waist and arm.

The expert is a :class:`~gala_exp.policies.base.Policy` (``reset``, ``get_action`` -> ``{"action.<part>":
(16, d)}`` absolute joint targets, ``get_modality_config``) with one more method, ``bind_env(env)``, through which
it reads the simulator (object, receptacle and lid poses): it runs in-process only, never behind the policy
server. :func:`gala_exp.eval.rollout.run_episode` calls ``bind_env`` before ``reset`` when a policy has it.

Script (right hand picks; the left hand closes a lid)::

    pregrasp  hand open, thumb rotated over the palm, beside the can (palm towards it), 8 cm to its right
    approach  slide sideways until the can sits against the palm
    grasp     close the four fingers and bend the thumb over the can's top        (hold)
    lift      12 cm up; if the can did not come along: open, back to pregrasp (at most 2 retries)
    top grasp (the can lying on its side, tilted past 45 degrees, when a grasp is planned — at the start, at a
              re-grasp, or found lying when the approach begins): the hand turned palm down about its fingers'
              axis and about the vertical until the fingers lie across the can's axis; over the can, down onto it
              (its centre 6 cm along the fingers, 3.5 cm under the palm), close, lift; carry without the turn
    carry     over the receptacle's centre, can bottom 4 cm above the rim
    release   lower to 1-2 cm above the rim, open the hand and turn the thumb back  (the can drops in)
    retreat   sideways away from the can, up, then towards the home pose
    lid       (lid task) left hand outside the open lid, sweeps it back over the vertical; it falls shut
    drawer    (drawer task) the left hand's straight fingers in front of the drawer's panel push it in to its stop
    hold      the last pose until the episode ends

Each phase lasts a whole number of 16-step chunks and is planned from the simulator state when the previous one
has been executed (closed loop at chunk boundaries). Within a phase the hand's path is a straight line with
smoothstep timing; every step's joint targets come from damped least squares on MuJoCo's site Jacobian
(``mj_jacSite``) over the waist (3) and one arm (7), position and orientation of the grip site, with a weak pull
towards a rest posture (arm-only reach falls short of the table, docs/design.md §14). The hand keeps robosuite's initial
"handshake" orientation (fingers forward, palm facing the body's midline, thumb up).

Measured success (the positive control: ``python -m gala_exp.envs.experts --episodes 10``, render=False,
episodes 0..9 of protocol seed 0, 2026-12-17)::

    gala_sim/PnPCanFromPlateToBin          10/10   242-247 steps
    gala_sim/PnPCanFromCuttingboardToPan   10/10   242-252 steps
    gala_sim/PnPCanFromPlacematToBasket    10/10   243-251 steps
    gala_sim/PnPCanToBoxClose              10/10   413-417 steps (the lid shuts ~150 steps after the can is in)
    gala_sim/PnPCanToDrawerClose           10/10   340-516 steps (2026-12-24; one push retried, ep. 5)
    gala_sim/PnPNovelBottleFromPlateToBin  10/10   237-238 steps (2026-12-24)

A can laid on its side at drawn headings (the top grasp; 2026-12-24, 30 episodes): 6/6 PlateToBin, 6/8
CuttingboardToPan, 6/8 PlacematToBasket, 5/8 BoxClose; the misses cluster at the two headings near 0.8 rad, where
the fingers must turn ~45 degrees clockwise (the IK's position error is 3 mm at 30 degrees, 2 cm at 60).
Knocked over on the way (``Knock``, with the disturbed execution of make_sim_demos_dart): 13/24 over the four
tasks.

No task or object failed in these 60 episodes; before the thumb was turned back at release, 1 lid episode in 10
failed (the thumb hooked the can's rim and dragged it onto the wall, where the lid jammed on it). Only the can is
used for the first five tasks (a side grasp: can 10/10, box 2/5, bread 1/5); the sixth moves robosuite's bottle
with the same grasp (10/10).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gala_exp.contracts.gr00t import ACTION_HORIZON, gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS

__all__ = ["SUCCESS_RATES", "ArmIK", "ScriptedExpert", "measure_success"]

#: task -> (successes, episodes) of ScriptedExpert measured as in the module docstring
SUCCESS_RATES: dict[str, tuple[int, int]] = {
    "gala_sim/PnPCanFromPlateToBin": (10, 10),
    "gala_sim/PnPCanFromCuttingboardToPan": (10, 10),
    "gala_sim/PnPCanFromPlacematToBasket": (10, 10),
    "gala_sim/PnPCanToBoxClose": (10, 10),
    "gala_sim/PnPCanToDrawerClose": (10, 10),
    "gala_sim/PnPNovelBottleFromPlateToBin": (10, 10),
}

#: where the can's centre sits in the grip-site frame when grasped (fingers along -y, palm normal +z; metres)
GRASP_OFFSET = np.array([0.0, -0.07, 0.045])
HAND_OPEN = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.3])  # fingers straight, thumb rotated over the palm
HAND_CLOSED = np.array([1.57, 1.57, 1.57, 1.57, 0.65, 1.3])
HAND_HOME = np.zeros(6)  # also the release: the thumb turned back too, or it hooks the can's rim on the way out
#: the top grasp of a can lying on its side: where its centre sits in the grip-site frame (palm down over it, the
#: fingers across its axis; they close over its far side)
TOP_GRASP_OFFSET = np.array([0.0, -0.06, 0.035])
TOP_CLEARANCE = 0.08  # the top grasp comes down onto the can from this far above its grasp pose (metres)


#: how far the straight fingers reach ahead of the grip site, along the hand's forward (world +x at home); metres
FINGERTIP_REACH = 0.11
CARRY_YAW = 0.8  # rad about world z: fingers turned towards the midline for the cross-body carry


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _smoothstep(n: int) -> np.ndarray:
    s = np.arange(1, n + 1) / n
    return s * s * (3 - 2 * s)


def _rot_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """Axis-angle-like orientation error (3,) from ``current`` to ``target`` (world frame, small-angle form)."""
    e = target @ current.T
    return 0.5 * np.array([e[2, 1] - e[1, 2], e[0, 2] - e[2, 0], e[1, 0] - e[0, 1]])


class ArmIK:
    """Damped least squares over waist (3) + one arm (7) for the grip site of ``side``'s hand.

    ``solve(qpos, pos, rot, q0)``: ``qpos`` the full MuJoCo qpos the other joints are read from, ``q0`` (10,) the
    start (waist yaw, pitch, roll, then the arm in GR00T order); returns (q (10,), position error m, orientation
    error). Joint limits are enforced by clipping each step; ``rest`` (10,) pulls weakly (weights ``rest_weight``).
    """

    def __init__(self, model, side: str, waist_joints, arm_joints, *, damping: float = 0.03,
                 rest_weight=(0.01, 0.15, 0.15) + (0.02,) * 7) -> None:
        import mujoco

        self.mj = mujoco
        self.model, self.side = model, side
        self.data = mujoco.MjData(model)
        names = list(waist_joints) + list(arm_joints)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
        self.qadr = np.array([model.jnt_qposadr[i] for i in ids])
        self.dadr = np.array([model.jnt_dofadr[i] for i in ids])
        self.lo, self.hi = model.jnt_range[ids, 0].copy(), model.jnt_range[ids, 1].copy()
        self.site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"gripper0_{side}_grip_site")
        self.damping = damping
        self.rest_w = np.asarray(rest_weight, float) ** 2
        self._jp, self._jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def fk(self, qpos: np.ndarray, q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        d = self.data
        d.qpos[:] = qpos
        if q is not None:
            d.qpos[self.qadr] = q
        self.mj.mj_kinematics(self.model, d)
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    def solve(self, qpos, pos, rot, q0, rest=None, iters: int = 40, w_ori: float = 0.6, lock_waist: bool = False):
        """``lock_waist``: move the arm only (the waist stays at ``q0[:3]``)."""
        d, m = self.data, self.model
        free = np.arange(3 if lock_waist else 0, 10)
        d.qpos[:] = qpos
        q = np.clip(np.asarray(q0, float).copy(), self.lo, self.hi)
        rest = q.copy() if rest is None else np.asarray(rest, float)
        ep = eo = np.inf
        for _ in range(iters):
            d.qpos[self.qadr] = q
            self.mj.mj_kinematics(m, d)
            self.mj.mj_comPos(m, d)
            ex = pos - d.site_xpos[self.site]
            er = _rot_error(rot, d.site_xmat[self.site].reshape(3, 3))
            ep, eo = float(np.linalg.norm(ex)), float(np.linalg.norm(er))
            if ep < 5e-4 and eo < 5e-3:
                break
            self.mj.mj_jacSite(m, d, self._jp, self._jr, self.site)
            cols = self.dadr[free]
            jac = np.vstack([self._jp[:, cols], w_ori * self._jr[:, cols]])
            err = np.concatenate([ex, w_ori * er])
            w = self.rest_w[free]
            h = jac.T @ jac + np.diag(self.damping ** 2 + w)
            q[free] = np.clip(q[free] + np.linalg.solve(h, jac.T @ err + w * (rest - q)[free]), self.lo[free],
                              self.hi[free])
        return q, ep, eo


@dataclass
class _Pose:
    """Joint targets of everything the expert commands (one env step)."""

    waist: np.ndarray
    right_arm: np.ndarray
    left_arm: np.ndarray
    right_hand: np.ndarray
    left_hand: np.ndarray

    def copy(self) -> _Pose:
        return _Pose(*(np.array(v, float) for v in (self.waist, self.right_arm, self.left_arm, self.right_hand,
                                                     self.left_hand)))

    def action(self) -> dict[str, np.ndarray]:
        return {f"action.{p}": np.asarray(getattr(self, p), np.float32) for p in GR1_BODY_PARTS}


class ScriptedExpert:
    """The scripted expert of every embedded task (module docstring). Picklable until bound.

    Args:
        horizon: actions per chunk (16). max_retries: re-grasps after a failed lift.
    """

    def __init__(self, horizon: int = ACTION_HORIZON, max_retries: int = 2) -> None:
        self.horizon, self.max_retries = int(horizon), int(max_retries)
        self.env = None
        self._ik: dict[str, ArmIK] = {}
        self.reset()

    # ------------------------------------------------------------------------------------------ Policy API
    def bind_env(self, env) -> None:
        """Read privileged state from ``env`` (a GR1TabletopEnv, or a gymnasium wrapper of one) from now on."""
        env = getattr(env, "unwrapped", env)
        if not hasattr(env, "scene") or not hasattr(env, "adapter"):
            raise TypeError(f"ScriptedExpert needs a GR1TabletopEnv (privileged state), got {type(env).__name__}")
        if env is not self.env:
            self.env = env
            a = env.adapter
            self._ik = {side: ArmIK(a.model, side, a.joint_names["waist"], a.joint_names[f"{side}_arm"])
                        for side in ("right", "left")}

    def reset(self, seed: int | None = None) -> None:
        self.queue: list[_Pose] = []
        self.phase, self.retries, self.last, self.log = "start", 0, None, []
        self.grasps: list[str] = []  # "side" | "top", one per (re)grasp planned

    def get_modality_config(self) -> dict[str, Any]:
        return gr1_modality_config(horizon=self.horizon)

    def get_action(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if self.env is None:
            raise RuntimeError("ScriptedExpert reads privileged simulator state: call bind_env(env) first (it runs "
                               "in-process only, never behind the policy server)")
        while len(self.queue) < self.horizon:
            self._plan_next()
        chunk, self.queue = self.queue[: self.horizon], self.queue[self.horizon:]
        return {k: np.stack([p.action()[k] for p in chunk]) for k in chunk[0].action()}

    # ------------------------------------------------------------------------------------------ state
    @property
    def _scene(self):
        return self.env.scene

    def _qpos(self) -> np.ndarray:
        return np.array(self._scene.sim.data._data.qpos)

    def _measured_pose(self) -> _Pose:
        s = self.env.adapter.read_state(self._scene.sim.data._data)
        return _Pose(s["state.waist"], s["state.right_arm"], s["state.left_arm"], HAND_HOME.copy(), HAND_HOME.copy())

    def _arm_q(self, pose: _Pose, side: str) -> np.ndarray:
        return np.concatenate([pose.waist, getattr(pose, f"{side}_arm")])

    def _grip(self, pose: _Pose, side: str) -> tuple[np.ndarray, np.ndarray]:
        return self._ik[side].fk(self._qpos_of(pose), self._arm_q(pose, side))

    def _qpos_of(self, pose: _Pose) -> np.ndarray:
        """The current qpos with the commanded joint targets of ``pose`` written in (for IK/FK on targets)."""
        qpos = self._qpos()
        a = self.env.adapter
        for part in ("waist", "right_arm", "left_arm"):
            qpos[a.qpos_address(part)] = getattr(pose, part)
        return qpos

    # ------------------------------------------------------------------------------------------ motion
    def _steps(self, chunks: int) -> int:
        return chunks * self.horizon

    def _move(self, side: str, pos: np.ndarray, rot: np.ndarray, chunks: int, hand=None, other_hand=None) -> None:
        """Append a straight-line move of ``side``'s grip site to (pos, rot) over ``chunks`` chunks."""
        from scipy.spatial.transform import Rotation

        start = self.last.copy()
        p0, r0 = self._grip(start, side)
        turn = (Rotation.from_matrix(r0).inv() * Rotation.from_matrix(rot)).as_rotvec()
        n = self._steps(chunks)
        ik = self._ik[side]
        q = self._arm_q(start, side)
        qpos = self._qpos_of(start)
        rest = np.concatenate([[0.0, 0.25, 0.0], q[3:]])
        other = "left" if side == "right" else "right"
        idle_p, idle_r = self._grip(start, other)  # the idle hand keeps its place in the world
        qi = self._arm_q(start, other)
        for s in _smoothstep(n):
            r = r0 @ Rotation.from_rotvec(s * turn).as_matrix()
            q, _, _ = ik.solve(qpos, p0 + s * (pos - p0), r, q, rest=rest)
            qpos[ik.qadr] = q
            qi = np.concatenate([q[:3], qi[3:]])
            qi, _, _ = self._ik[other].solve(qpos, idle_p, idle_r, qi, lock_waist=True, iters=20)
            qpos[self._ik[other].qadr] = qi
            pose = self.last.copy()
            pose.waist = q[:3]
            setattr(pose, f"{side}_arm", q[3:])
            setattr(pose, f"{other}_arm", qi[3:])
            if hand is not None:
                setattr(pose, f"{side}_hand", np.asarray(hand, float))
            if other_hand is not None:
                setattr(pose, f"{other}_hand", np.asarray(other_hand, float))
            self.queue.append(pose)
            self.last = pose

    def _hold(self, chunks: int, **hands) -> None:
        """Stay put for ``chunks`` chunks, ramping the hands to the given targets (``right_hand=..``)."""
        start = self.last.copy()
        n = self._steps(chunks)
        for s in _smoothstep(max(n // 2, 1)).tolist() + [1.0] * (n - max(n // 2, 1)):
            pose = start.copy()
            for k, v in hands.items():
                setattr(pose, k, (1 - s) * getattr(start, k) + s * np.asarray(v, float))
            self.queue.append(pose)
            self.last = pose

    # ------------------------------------------------------------------------------------------ the script
    def _lying(self) -> bool:
        """Whether the can lies on its side (tilted past the failure modes' TIPPED_RAD): the side grasp cannot
        take it; the top grasp does."""
        from gala_exp.envs.scene import TIPPED_RAD

        return self._scene.can_tilt() > TIPPED_RAD

    def _top_rot(self) -> np.ndarray:
        """The top grasp's grip-site rotation: the home orientation turned palm down (about the fingers' axis),
        then about the world's vertical until the fingers lie across the lying can's axis (of the two such
        headings, the one nearer straight ahead)."""
        axis = self._scene.object_rot()[:, 2]
        heading = float(np.arctan2(axis[1], axis[0])) + np.pi / 2
        heading = (heading + np.pi / 2) % np.pi - np.pi / 2  # in [-pi/2, pi/2)
        c, s = np.cos(-np.pi / 2), np.sin(-np.pi / 2)
        palm_down = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]) @ self.rot["right"]
        return _rz(heading) @ palm_down

    def _plan_next(self) -> None:
        sc = self._scene
        if self.last is None:
            self.last = self._measured_pose()
            self.home = self.last.copy()
            self.rot = {side: self._grip(self.home, side)[1] for side in ("right", "left")}
            self.top = False
        obj = sc.object_pos()
        rot = self.rot["right"]
        self.log.append(self.phase)
        if self.phase in ("start", "regrasp"):
            if self.phase == "regrasp":
                self._hold(1, right_hand=HAND_OPEN)
            self.top = self._lying()
            self.grasps.append("top" if self.top else "side")
            up = self._grip(self.last, "right")[0].copy()
            if self.top:  # over the lying can, palm down, then down to just above it
                self.grasp_rot = self._top_rot()
                target = obj - self.grasp_rot @ TOP_GRASP_OFFSET
                up[2] = max(up[2], target[2] + TOP_CLEARANCE)
                self._move("right", np.array([target[0], target[1], up[2]]), self.grasp_rot, 2, hand=HAND_OPEN)
                self._move("right", target + np.array([0.0, 0.0, 0.03]), self.grasp_rot, 2, hand=HAND_OPEN)
            else:
                self.grasp_rot = rot
                target = obj - rot @ GRASP_OFFSET + np.array([0.0, -0.08, 0.01])
                up[2] = max(up[2], target[2] + 0.06)
                self._move("right", np.array([target[0], target[1], up[2]]), rot, 2, hand=HAND_OPEN)
                self._move("right", target, rot, 2, hand=HAND_OPEN)
            self.phase = "approach"
        elif self.phase == "approach":
            if self._lying() != self.top:  # the can fell (or was stood up) on the way: plan the other grasp
                self.phase = "regrasp"
                self._plan_next()
                return
            if self.top:
                self._move("right", obj - self.grasp_rot @ TOP_GRASP_OFFSET, self.grasp_rot, 1, hand=HAND_OPEN)
            else:
                self._move("right", obj - rot @ GRASP_OFFSET + np.array([0.0, 0.0, 0.01]), rot, 2, hand=HAND_OPEN)
            self.phase = "grasp"
        elif self.phase == "grasp":
            self._hold(2, right_hand=HAND_CLOSED)
            self.phase = "lift"
        elif self.phase == "lift":
            self.obj_z0 = obj[2]
            p, _ = self._grip(self.last, "right")
            self._move("right", p + np.array([0.0, 0.0, 0.12]), self.grasp_rot, 2, hand=HAND_CLOSED)
            self.phase = "check"
        elif self.phase == "check":
            if obj[2] - self.obj_z0 < 0.06 and self.retries < self.max_retries:
                self.retries += 1
                self.phase = "regrasp"
                self._plan_next()
                return
            self._carry(obj)
            self.phase = "release"
        elif self.phase == "release":
            p, r = self._grip(self.last, "right")
            self._move("right", p + np.array([0.0, 0.0, -self.lower]), self.carry_rot, 1, hand=HAND_CLOSED)
            self._hold(2, right_hand=HAND_HOME)
            self.phase = "retreat"
        elif self.phase == "retreat":
            p, r = self._grip(self.last, "right")
            if self.top:  # straight up, off the can's top
                away = np.array([0.0, 0.0, 0.09])
            else:
                away = -r[:, 2] * np.array([1.0, 1.0, 0.0])  # against the palm normal, horizontally
                away = 0.09 * away / max(np.linalg.norm(away), 1e-9)
            self._move("right", p + away, self.carry_rot, 1, hand=HAND_HOME)
            self._move("right", p + away + np.array([0.0, 0.0, 0.06]), self.carry_rot, 1, hand=HAND_HOME)
            self._move("right", self._grip(self.home, "right")[0], rot, 2, hand=HAND_HOME)
            spec = self.env.task_spec
            self.phase = "lid" if spec.close_lid else "drawer" if spec.close_drawer else "hold"
        elif self.phase in ("lid", "lid_retry"):
            self._close_lid()
            self.phase = "lid_check"
        elif self.phase in ("drawer", "drawer_retry"):
            self._close_drawer()
            self.phase = "drawer_check"
        elif self.phase == "drawer_check":
            if not sc.success_terms()["drawer_closed"] and self.retries < self.max_retries + 1:
                self.retries += 1
                self.phase = "drawer_retry"
            else:
                self.phase = "hold"
            self._hold(1)
        elif self.phase == "lid_check":
            if sc.lid_angle() > 0.6 and self.retries < self.max_retries + 1:
                self.retries += 1
                self.phase = "lid_retry"
            else:
                self.phase = "hold"
            self._hold(1)
        else:
            self._hold(1)

    def _carry(self, obj: np.ndarray) -> None:
        sc, rot = self._scene, self.rot["right"]
        held = obj - self._ik["right"].fk(self._qpos())[0]  # the can relative to the measured grip site
        c, rrot = sc.receptacle_frame()
        rim = c[2] + rrot[2, 2] * (sc.receptacle_interior()[1][2] - sc.obj_half_height)
        goal_obj = np.array([c[0], c[1], rim + sc.obj_half_height + 0.04])
        if sc.spec.close_drawer:  # over the part of the drawer that is out of its cabinet
            dx, wall = sc.receptacle.size[0], sc.receptacle.wall
            out = sc.drawer_opening()
            goal_obj[:2] = (c + rrot @ np.array([-dx / 2 + (wall + out) / 2, 0.0, 0.0]))[:2]
        if sc.spec.close_lid:  # keep clear of the lid leaning out on the +y side
            goal_obj[1] -= 0.01
        grasp = self.grasp_rot
        self.carry_rot = grasp if self.top else _rz(CARRY_YAW) @ grasp
        held = self.carry_rot @ (grasp.T @ held)  # the can turns with the hand
        self._move("right", goal_obj - held, self.carry_rot, 3, hand=HAND_CLOSED)
        self.lower = 0.025

    def _close_lid(self) -> None:
        sc = self._scene
        rot = self.rot["left"]
        c, rrot = sc.receptacle_frame()
        size = sc.receptacle.size
        hinge = c + rrot @ np.array([0.0, size[1] / 2, size[2] / 2])
        x = c[0] - 0.05
        self._move("left", np.array([x, hinge[1] + 0.13, hinge[2] + 0.17]), rot, 3, hand=HAND_HOME)
        self._move("left", np.array([x, hinge[1] + 0.11, hinge[2] + 0.09]), rot, 1, hand=HAND_HOME)
        self._move("left", np.array([x, hinge[1] - 0.05, hinge[2] + 0.08]), rot, 2, hand=HAND_HOME)
        self._move("left", np.array([x - 0.06, hinge[1] - 0.02, hinge[2] + 0.18]), rot, 2, hand=HAND_HOME)

    def _close_drawer(self) -> None:
        """The left hand's straight fingers in front of the drawer's panel, then pushing it in to its stop."""
        sc = self._scene
        rot = self.rot["left"]
        c, rrot = sc.receptacle_frame()
        out = rrot[:, 0] * -1.0  # the drawer's opening direction (towards the robot), world
        panel = c + rrot @ sc.receptacle.panel_front
        tip = FINGERTIP_REACH
        start = panel + out * (tip + 0.05)
        self._move("left", start + np.array([0.0, 0.0, 0.08]), rot, 3, hand=HAND_HOME)
        self._move("left", start, rot, 1, hand=HAND_HOME)
        pushed = panel - out * (sc.drawer_opening() + 0.015) + out * tip
        self._move("left", pushed, rot, 3, hand=HAND_HOME)
        self._move("left", pushed + out * 0.08 + np.array([0.0, 0.0, 0.06]), rot, 1, hand=HAND_HOME)


def measure_success(task: str, seeds, *, env=None, max_steps: int = 720, verbose: bool = False) -> dict:
    """The expert's success on ``task`` for each episode seed (render=False), through App. C's
    :func:`~gala_exp.eval.rollout.run_episode` (chunks of 16, success OR-accumulated; the episode seed is
    ``episode_seed(0, task, s)``). Returns ``{"task", "n", "successes", "rate", "failed", "steps"}``."""
    from gala_exp.envs.gr1_tabletop import GR1TabletopEnv
    from gala_exp.contracts.rollout import run_episode

    own = env is None
    env = env or GR1TabletopEnv(task, render=False, max_steps=max_steps)
    expert = ScriptedExpert()
    seeds = [int(s) for s in seeds]
    ok, failed, steps = 0, [], []
    try:
        for s in seeds:
            rec, _ = run_episode(env, expert, task=task, episode=s, seed=0, max_steps=max_steps)
            ok += rec.success
            steps.append(rec.steps)
            if not rec.success:
                failed.append(s)
            if verbose:
                print(task, s, rec.success, rec.steps, expert.log, env.success_terms(), flush=True)
    finally:
        if own:
            env.close()
    return {"task": task, "n": len(seeds), "successes": ok, "rate": ok / len(seeds) if seeds else float("nan"),
            "failed": failed, "steps": steps}


def main(argv=None) -> int:
    """``python -m gala_exp.envs.experts [--tasks ...] [--episodes 10]``: the positive control, one line per
    task, and a JSON summary on the last line."""
    import argparse
    import json

    from gala_exp.envs.tasks import TASKS

    p = argparse.ArgumentParser(prog="python -m gala_exp.envs.experts", description=measure_success.__doc__)
    p.add_argument("--tasks", nargs="*", default=list(TASKS))
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--verbose", action="store_true")
    args = p.parse_args(argv)
    out = []
    for t in args.tasks:
        r = measure_success(t, range(args.episodes), verbose=args.verbose)
        print(f"{t}: {r['successes']}/{r['n']} (failed episodes {r['failed']}; steps {r['steps']})", flush=True)
        out.append(r)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
