"""The embedded GR-1 tabletop suite as gymnasium envs in RoboCasa's GR-1 observation/action layout.

::

    env = GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", image_size=128, render=True, max_steps=720)
    obs, info = env.reset(seed=3)                 # same seed -> same layout (robosuite's placement rng is seeded)
    obs["video.ego_view"]      (128, 128, 3) uint8  head camera, upright, letterboxed as RoboCasa stores it
    obs["state.left_arm"]      (7,) float32 rad     also right_arm (7), left_hand / right_hand (6), waist (3)
    obs["annotation.human.coarse_action"]  str      the task's instruction
    obs, reward, terminated, truncated, info = env.step({"action.left_arm": (7,), ..., "action.waist": (3,)})
        terminated: success (info["success"]); truncated: max_steps env steps without it; reward = float(success)

Actions are absolute joint targets in radians (hands: the six driving-joint angles), mapped onto robosuite's 32-d
vector by :class:`~gala_exp.envs.adapter.GR1Adapter`; the head is held at a fixed target (``HEAD_TARGET``).
States are read from MuJoCo by joint name, after an ``mj_forward`` that brings positions and contacts up to the
stepped ``qpos`` (robosuite's lite physics leaves them one substep behind), so the state, the frame, the success
check and ``get_sim_state()`` describe the same instant.

Ego view: camera ``robot0_robotview`` (GR1's head camera, fovy 50), rendered upside down by MuJoCo and flipped
upright here, then letterboxed as RoboCasa's ``ego_view`` frames are: content 168 rows x 256 columns at rows
43..210 of a 256 x 256 frame (measured on RoboCasa's GR-1 tabletop videos), i.e. content rows
[43/256, 211/256) of the frame's height and the full width, black bars above and below. Any ``image_size`` is
letterboxed by the same fractions (128: rows 22..105, 84 content rows); the camera renders the content band
directly at its size (no resampling). With ``render=False`` nothing is rendered, the key is absent, and no
OpenGL context is made (the fast path for scripted rollouts).

``camera="robocasa"`` renders the content band from RoboCasa's own GR-1 ego camera instead (its mount, pose and
77-degree field of view, read from RoboCasa's source; ``scene.ROBOCASA_EGO``), as the crop its datasets store
(``scene.ROBOCASA_EGO_CROP``, resized into the band) — rendered directly at the band's size, so it costs what the
default does; within 2.3/255 (128 px) and 1.5/255 (256 px) mean per pixel of rendering RoboCasa's 1280 x 800 frame
and cropping and resizing it as RoboCasa does (tested: the difference is anti-aliasing). The default stays
``robotview``: the demonstrations and policies here were made with it.

Replay: ``get_sim_state()`` (MuJoCo's flattened ``[time, qpos, qvel]``) / ``set_sim_state(state)`` +
``render_ego()``: after ``reset(seed=s)`` (which compiles nothing: the model is built once, ``hard_reset=False``),
setting a state saved during an episode of seed s and rendering gives the frame that episode showed.

Why not robosuite's GymWrapper (docs/design.md §14): it reports the horizon as ``terminated``, has no success, does not
seed the placement on ``reset(seed=)``, and its ``metadata = None`` breaks gymnasium's vector envs.

CLI: ``python -m gala_exp.envs.gr1_tabletop contact-sheet --out sheet.png`` renders each task's reset view for
several seeds into one labelled PNG (:func:`contact_sheet`).
"""

from __future__ import annotations

import argparse
import string
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from gala_exp.contracts.gr00t import LANGUAGE_KEY, PRIVILEGED_KEY, VIDEO_KEY
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS
from gala_exp.envs.tasks import TASKS, get_task

__all__ = ["CAMERAS", "EGO_CAMERA", "EGO_CONTENT_ROWS", "PRIVILEGED_KEY", "GR1TabletopEnv", "PhysicsUnstableError",
           "SimEnvFactory", "contact_sheet", "letterbox_rows", "main"]

EGO_CAMERA = "robot0_robotview"
#: ego cameras: robosuite's GR-1 head camera (the default) or RoboCasa's (module docstring)
CAMERAS = ("robotview", "robocasa")
# PRIVILEGED_KEY (re-exported from contracts.gr00t): with ``privileged=True``, the
# :meth:`GR1TabletopEnv.environment_state` in every observation (the demonstrations' ``observation.environment_state``)
#: MuJoCo resets the simulation after NaN / Inf / huge positions, velocities or accelerations (these warnings)
_RESET_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                                         mujoco.mjtWarning.mjWARN_BADQACC))

#: RoboCasa's ego_view letterbox: content rows [43, 211) of 256, as fractions of the frame height
EGO_CONTENT_ROWS = (43 / 256, 211 / 256)
#: the head's fixed joint target (yaw, roll, pitch; rad). *Reading*: pitched 0.1 rad down, so that at reset the whole
#: workspace — sources near the table's edge included — is in view (at 0 the plate is cut by the lower bar; the
#: contact sheet shows both)
HEAD_TARGET = (0.0, 0.0, 0.1)
STATE_MARGIN = 0.25  # rad: observation bounds = joint ranges widened by this (MuJoCo's limits are soft)
CHARSET = string.ascii_letters + string.digits + string.punctuation + " "


def letterbox_rows(size: int) -> tuple[int, int]:
    """(first, end) content rows of a ``size`` x ``size`` ego frame (half-up rounding of EGO_CONTENT_ROWS)."""
    if size < 8:
        raise ValueError(f"image_size must be >= 8, got {size}")
    top, end = (int(np.floor(f * size + 0.5)) for f in EGO_CONTENT_ROWS)
    return top, end


class PhysicsUnstableError(RuntimeError):
    """The simulation blew up and MuJoCo reset it: the episode's outcome means nothing (the protocol records the
    episode as a failure with this error)."""


class GR1TabletopEnv(gym.Env):
    """One embedded task as a gymnasium env (module docstring).

    Args:
        task: a :data:`~gala_exp.envs.tasks.TASKS` id (or its short name).
        image_size: side of the square ego frame. render: False = no camera, no ``video.ego_view``.
        max_steps: env steps before ``truncated`` (App. C: 720). control_freq: Hz (robosuite's 20, as RoboCasa).
        settle_steps: steps of the home pose run inside ``reset`` so the placed objects come to rest.
        head_target: the head's fixed joint target (yaw, roll, pitch), rad (default HEAD_TARGET).
        visual_max_faces: the robot's visual-mesh face budget (scene.VISUAL_MAX_FACES; None: the shipped meshes).
        privileged: observations also carry ``state.environment`` (:meth:`environment_state`): the privileged
            control only, never a policy that should act from the image.
        camera: ``robotview`` (robosuite's GR-1 head camera) | ``robocasa`` (RoboCasa's ego camera and dataset
            crop; module docstring).
        fast_control: :meth:`TabletopScene.step`'s control step (robosuite's arithmetic, bit for bit, at a fraction
            of its Python cost); False: robosuite's own ``step``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, task: str, image_size: int = 128, render: bool = True, max_steps: int = 720, *,
                 control_freq: int = 20, settle_steps: int = 5, head_target=HEAD_TARGET,
                 visual_max_faces: int | None | str = "default", privileged: bool = False,
                 camera: str = "robotview", fast_control: bool = True) -> None:
        from gala_exp.envs.adapter import GR1Adapter
        from gala_exp.envs.scene import ROBOCASA_CROP_CAMERA, VISUAL_MAX_FACES, TabletopScene

        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.task_spec = get_task(task)
        self.task = self.task_spec.id
        self.instruction = self.task_spec.instruction
        self.image_size, self.render_images = int(image_size), bool(render)
        self.privileged = bool(privileged)
        self.rows = letterbox_rows(self.image_size)
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
        self.camera = camera
        self._ego_camera = ROBOCASA_CROP_CAMERA if camera == "robocasa" else EGO_CAMERA  # the MuJoCo camera rendered
        self.max_steps, self.settle_steps = int(max_steps), int(settle_steps)
        self.render_mode = "rgb_array" if render else None
        self.metadata = {**self.metadata, "render_fps": control_freq}
        faces = VISUAL_MAX_FACES if visual_max_faces == "default" else visual_max_faces
        crop = (self.image_size, self.rows[1] - self.rows[0]) if render and camera == "robocasa" else None
        self.scene = TabletopScene(self.task_spec, render=render, control_freq=control_freq, visual_max_faces=faces,
                                   robocasa_crop=crop, fast_control=fast_control)
        for name in list(self.scene._observables):  # we read MuJoCo directly; robosuite's sensors only cost time
            self.scene.modify_observable(name, "enabled", False)
        if render:
            # the software GL of a CPU machine rasterises the scene's mesh triangles once more for the table's
            # reflection: without it a 128x128 ego frame renders 2x faster, its pixels move by 0.17 of 255 on
            # average (measured), and the lights cast no shadows either way (the robot's visual meshes are
            # decimated besides: scene.VISUAL_MAX_FACES)
            ctx = self.scene.sim._render_context_offscreen
            ctx.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        self.adapter = GR1Adapter.from_scene(self.scene, head_target=head_target)
        self.home = self._home_action()

        spaces: dict[str, gym.Space] = {}
        if render:
            spaces[VIDEO_KEY] = gym.spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        for part, d in GR1_BODY_PARTS.items():
            lo, hi = self.adapter.limits[part]
            spaces[f"state.{part}"] = gym.spaces.Box((lo - STATE_MARGIN).astype(np.float32),
                                                     (hi + STATE_MARGIN).astype(np.float32), (d,), np.float32)
        if self.privileged:
            spaces[PRIVILEGED_KEY] = gym.spaces.Box(-np.inf, np.inf, (6,), np.float64)
        spaces[LANGUAGE_KEY] = gym.spaces.Text(max_length=256, min_length=1, charset=CHARSET)
        self.observation_space = gym.spaces.Dict(spaces)
        self.action_space = gym.spaces.Dict({f"action.{p}": gym.spaces.Box(*(x.astype(np.float32) for x in self.adapter.limits[p]), (d,), np.float32)
                                             for p, d in GR1_BODY_PARTS.items()})
        self.t, self._ended, self._reset_done = 0, False, False
        self.layout_seed: int | None = None

    # ------------------------------------------------------------------------------------------------ helpers
    def _home_action(self) -> dict[str, np.ndarray]:
        """robosuite's initial arm pose (elbows at -1.57), waist straight, hands open: what reset settles under."""
        init = np.asarray(self.scene.robots[0].init_qpos, np.float64)
        names = self.scene.robots[0].robot_joints
        q = dict(zip(names, init))
        out = {}
        for part in GR1_BODY_PARTS:
            if part.endswith("_hand"):
                out[f"action.{part}"] = self.adapter.hand_range[part.removesuffix("_hand")][0].copy()
            else:
                out[f"action.{part}"] = np.array([q[j] for j in self.adapter.joint_names[part]])
        return out

    def render_ego(self) -> np.ndarray:
        """The ego frame of the current simulator state: (S, S, 3) uint8, upright, letterboxed."""
        if not self.render_images:
            raise RuntimeError("this env was made with render=False: no camera to render (make it with render=True)")
        top, end = self.rows
        # robosuite renders into whichever GL context is current: another env's or renderer's may be
        self.scene.sim._render_context_offscreen.gl_ctx.make_current()
        content = self.scene.sim.render(camera_name=self._ego_camera, width=self.image_size, height=end - top)
        frame = np.zeros((self.image_size, self.image_size, 3), np.uint8)
        frame[top:end] = content[::-1]  # MuJoCo's offscreen buffer is bottom-up
        return frame

    def environment_state(self) -> np.ndarray:
        """(6,) float64, privileged: the can's centre and the receptacle's centre (world frame, metres) — what the
        demonstrations record as ``observation.environment_state`` for the state-based control."""
        return np.concatenate([self.scene.object_pos(), self.scene.receptacle_frame()[0]]).astype(np.float64)

    def episode_milestones(self) -> dict[str, Any]:
        """How far this episode got, for telling failures apart: the first step (1-based) at which each of
        :meth:`TabletopScene.progress_terms` held (None: never) — ``touched``, ``lifted``, ``tipped``,
        ``in_receptacle`` (and ``lid_closed``) — and ``tipped_now``, ``in_receptacle_now``: the state at the last
        step. Reads the simulator only; the episode is unchanged."""
        if not self._reset_done:
            raise RuntimeError("call reset() before episode_milestones()")
        now = self.scene.progress_terms(self._rest_z)
        return {**self._milestones, "tipped_now": now["tipped"], "in_receptacle_now": now["in_receptacle"]}

    def skip_next_frame(self) -> None:
        """The next ``step``'s observation comes without ``video.ego_view`` (not rendered: a 128x128 frame costs
        ~7x the step). App. C's protocol calls it for every step of a chunk but its last, after which the policy
        is queried: the policy sees a fresh frame each time it looks, and the episode runs ~5x faster."""
        self._skip_frame = True

    def observation(self) -> dict[str, Any]:
        """The observation of the simulator's current state, as ``step`` returns it (e.g. after
        :meth:`set_sim_state`: a demonstration's frame as a policy would have seen it)."""
        return self._obs()

    def _obs(self) -> dict[str, Any]:
        obs: dict[str, Any] = {}
        skip, self._skip_frame = getattr(self, "_skip_frame", False), False
        if self.render_images and not skip:
            obs[VIDEO_KEY] = self.render_ego()
        # float32, as RoboCasa's GR-1 envs and its datasets give the joints (the simulator's own are float64)
        obs.update({k: v.astype(np.float32) for k, v in self.adapter.read_state(self.scene.sim.data._data).items()})
        if self.privileged:
            obs[PRIVILEGED_KEY] = self.environment_state()
        obs[LANGUAGE_KEY] = self.instruction
        return obs

    def success_terms(self) -> dict[str, bool]:
        return self.scene.success_terms()

    # ------------------------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: Mapping | None = None):
        """New layout: from ``seed`` when given (same seed, same layout), else drawn from the env's generator."""
        super().reset(seed=seed)
        self.layout_seed = int(seed) if seed is not None else int(self.np_random.integers(2**63 - 1))
        # the samplers and robosuite hold this Generator object: reseed it in place
        self.scene.rng.bit_generator.state = np.random.default_rng(self.layout_seed).bit_generator.state
        self.scene.reset()
        vec = self.adapter.to_vector(self.home)
        for _ in range(self.settle_steps):
            self.scene.step(vec)
        self.scene.sim.forward()
        self.scene.timestep = 0
        self.t, self._ended, self._reset_done = 0, False, True
        self._rest_z = float(self.scene.object_pos()[2])
        self._milestones: dict[str, int | None] = {k: None for k in self.scene.progress_terms(self._rest_z)}
        return self._obs(), {"success": False, "layout_seed": self.layout_seed}

    def step(self, action: Mapping[str, np.ndarray]):
        if not self._reset_done:
            raise RuntimeError("call reset() before step()")
        if self._ended:
            raise RuntimeError(f"the episode ended at step {self.t}: call reset() before stepping again")
        vec = self.adapter.to_vector(action)
        data = self.scene.sim.data._data
        unstable_before = [int(data.warning[w].number) for w in _RESET_WARNINGS]
        self.scene.step(vec)
        if [int(data.warning[w].number) for w in _RESET_WARNINGS] != unstable_before:
            # MuJoCo resets the whole simulation when the state blows up (mjWARN_BADQ*): the objects jump
            # back to their model positions, which can even pass a success check. That is no outcome of the policy.
            self._ended = True
            raise PhysicsUnstableError(f"{self.task}: the physics became unstable at step {self.t + 1} (MuJoCo "
                                       "reset the simulation: NaN, Inf or huge accelerations); the episode is void")
        # robosuite's lite physics ends a step on mj_step2: positions, contacts and a render would lag qpos by one
        # substep; recompute them so the frame, the state and the success check all describe get_sim_state()
        self.scene.sim.forward()
        self.t += 1
        terms = self.scene.success_terms()  # the scene's _check_success: all of them
        for name, now in self.scene.progress_terms(self._rest_z, terms).items():
            if now and self._milestones.get(name) is None:
                self._milestones[name] = self.t
        success = all(terms.values())
        truncated = (not success) and self.t >= self.max_steps
        self._ended = success or truncated
        return self._obs(), float(success), success, truncated, {"success": success}

    def render(self):
        return self.render_ego() if self.render_images else None

    def close(self) -> None:
        scene = getattr(self, "scene", None)
        if scene is not None:
            scene.close()
            self.scene = None

    # ------------------------------------------------------------------------------------------------ replay
    def get_sim_state(self) -> np.ndarray:
        """MuJoCo's flattened state ``[time, qpos (nq), qvel (nv)]`` (float64)."""
        return np.array(self.scene.sim.get_state().flatten(), np.float64)

    def set_sim_state(self, state: np.ndarray) -> None:
        """Restore a :meth:`get_sim_state` vector (same task) and recompute kinematics; rendering shows it."""
        state = np.asarray(state, np.float64)
        m = self.scene.sim.model
        n = 1 + m.nq + m.nv
        if state.shape != (n,):
            raise ValueError(f"a sim state of {self.task} has shape ({n},) = 1 + nq {m.nq} + nv {m.nv}, got "
                             f"{state.shape}")
        self.scene.sim.set_state_from_flattened(state)
        self.scene.sim.forward()


class SimEnvFactory:
    """Picklable ``task -> GR1TabletopEnv`` (protocol.evaluate's ``env_factory``)."""

    def __init__(self, image_size: int = 128, render: bool = True, max_steps: int = 720, **env_kwargs) -> None:
        self.image_size, self.render, self.max_steps, self.env_kwargs = int(image_size), bool(render), int(max_steps), env_kwargs

    @property
    def tasks(self) -> list[str]:
        """Every task id of the embedded suite (``evaluator.tasks=null`` / ``make_sim_demos`` read it)."""
        return list(TASKS)

    def __call__(self, task: str) -> GR1TabletopEnv:
        return GR1TabletopEnv(task, image_size=self.image_size, render=self.render, max_steps=self.max_steps,
                              **self.env_kwargs)

    def __repr__(self) -> str:
        return (f"SimEnvFactory(image_size={self.image_size}, render={self.render}, max_steps={self.max_steps}"
                + "".join(f", {k}={v!r}" for k, v in self.env_kwargs.items()) + ")")


# ---------------------------------------------------------------------------------------------------- contact sheet
def contact_sheet(out: str | Path, tasks: Sequence[str] | None = None, seeds: Sequence[int] = (0, 1, 2, 3),
                  image_size: int = 256, camera: str = "robotview") -> Path:
    """Render the reset ego view (``camera``: :data:`CAMERAS`) of every task for every seed into one PNG grid (rows:
    tasks, columns: seeds), each tile labelled with the task's short name and the seed. Returns the path."""
    from PIL import Image, ImageDraw

    tasks = list(tasks or TASKS)
    label_h, pad = 14, 4
    tw, th = image_size, image_size + label_h
    sheet = Image.new("RGB", (pad + len(seeds) * (tw + pad), pad + len(tasks) * (th + pad)), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    for r, task in enumerate(tasks):
        env = GR1TabletopEnv(task, image_size=image_size, render=True, camera=camera)
        try:
            for c, seed in enumerate(seeds):
                obs, _ = env.reset(seed=int(seed))
                x, y = pad + c * (tw + pad), pad + r * (th + pad)
                sheet.paste(Image.fromarray(obs[VIDEO_KEY]), (x, y + label_h))
                draw.text((x + 2, y + 1), f"{env.task_spec.short} seed={seed}", fill=(0, 0, 0))
        finally:
            env.close()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(out)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gala_exp.envs.gr1_tabletop", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    cs = sub.add_parser("contact-sheet", help="reset views of every task for several seeds, one labelled PNG")
    cs.add_argument("--out", required=True)
    cs.add_argument("--tasks", nargs="*", default=None, help=f"task ids (default: all {len(TASKS)})")
    cs.add_argument("--seeds", nargs="*", type=int, default=[0, 1, 2, 3])
    cs.add_argument("--size", type=int, default=256, help="ego frame side in pixels")
    cs.add_argument("--camera", choices=CAMERAS, default="robotview", help="the ego camera (module docstring)")
    sub.add_parser("tasks", help="list the task ids and instructions")
    args = p.parse_args(argv)
    if args.cmd == "tasks":
        for t, spec in TASKS.items():
            print(f"{t}\t{spec.instruction}")
        return 0
    path = contact_sheet(args.out, args.tasks, args.seeds, args.size, args.camera)
    print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
