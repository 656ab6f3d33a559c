"""Test utilities shared by every test folder: the repository paths and composing the real Hydra config.

A module of its own, not conftest.py: several folders have a conftest.py, and `from conftest import` would pick
whichever was imported first."""

from __future__ import annotations

import os
from pathlib import Path

import torch


REPO = Path(__file__).resolve().parents[1]
CONF = REPO / "conf"
#: reference data kept with the tests: GR00T's RoboCasa-GR1 meta, a dataset lerobot 0.4.4 wrote, the RoboCasa tasks
REFERENCE = REPO / "tests" / "artifacts" / "reference"
os.environ.setdefault("GALA_ROOT", str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
os.environ.setdefault("WANDB_MODE", "offline")  # never the network in tests
os.environ.setdefault("WANDB_SILENT", "true")


def compose_config(overrides=(), *, tmp_path: Path, data_dir: Path | None = None, conf_dir: Path = CONF,
                   return_hydra_config: bool = False):
    """Compose conf/config.yaml as run.py would, with every output path inside `tmp_path`. `conf_dir` is another
    config tree (a test's edited copy of conf/); `return_hydra_config` keeps the `hydra` node (sweeper params)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import gala_exp.config  # noqa: F401  (as run.py: registers the schemas and the resolver conf/ names)

    GlobalHydra.instance().clear()
    paths = [f"paths.output_dir={tmp_path / 'out'}", f"paths.log_dir={tmp_path / 'logs'}",
             f"paths.work_dir={tmp_path}"]
    if data_dir is not None:
        paths.append(f"paths.data_dir={data_dir}")
    try:
        with initialize_config_dir(config_dir=str(conf_dir), version_base="1.3"):
            return compose(config_name="config", overrides=[*paths, *overrides],
                           return_hydra_config=return_hydra_config)
    finally:
        GlobalHydra.instance().clear()


def record_margin(record_property, name: str, value: float, bound: float, *, below: bool = True) -> None:
    """Record a thresholded stochastic result for `scripts/robustness_sweep.py` (a junit-xml property): ``value``
    must lie below ``bound`` (``below``) or above it. The margin the sweep reports is bound / value (below) or
    value / bound (above): how many times inside its bound the result landed. A no-op when ``record_property`` is
    None (a helper called without the fixture)."""
    import json

    if record_property is not None:
        record_property(f"margin:{name}", json.dumps({"value": float(value), "bound": float(bound),
                                                      "below": bool(below)}))


class StandInHead(torch.nn.Module):
    """The action head's sizes (a 16-step chunk of the 128-wide padded action) and one parameter for its device and
    dtype: what VLAPolicy reads from a model's head, for stand-in modules that answer queries themselves."""

    def __init__(self, action_horizon: int = 16, action_dim: int = 128) -> None:
        super().__init__()
        self.action_horizon, self.action_dim = action_horizon, action_dim
        self.anchor = torch.nn.Parameter(torch.zeros(()))


def small_datamodule(sources: dict, *, batch_size: int = 4, num_points: int = 128, goal_offset_s: float = 0.2):
    """A set-up stage-1 DataModule over `sources` ({name: {embodiment, root, cameras}}) at test sizes: two views of
    24 x 32, one validation episode per source, no augmentation, in-process loading."""
    from gala_exp.data.datamodule import GalaDataModule

    dm = GalaDataModule(sources, num_views=2, image_size=(24, 32), num_points=num_points, batch_size=batch_size,
                        num_workers=0, goal_offset_s=goal_offset_s, min_val_episodes=1, augment=None, seed=0)
    dm.setup()
    return dm


class StandInReconstructor:
    """A hand reconstructor (``gala_exp.hands.landmarks.HandReconstructor``) whose answer is a closed form of the
    intrinsics it is given and the frames' size: hand h's 21 keypoints unprojected through K from pixels
    ((0.3 + 0.4 h + 0.01 j) W, (0.4 + 0.01 j) H) at ``depth``; the right hand found in every frame, the left in
    even ones; its first ``vertices`` keypoints are its mesh."""

    topology = "stand_in"

    def __init__(self, depth: float = 0.5, vertices: int = 5) -> None:
        self.depth, self.vertices = float(depth), int(vertices)

    def faces(self):
        import numpy as np

        return np.array([[i, i + 1, i + 2] for i in range(self.vertices - 2)], dtype=np.int64)

    @staticmethod
    def keypoints(K, width: int, height: int, frames: int, depth: float = 0.5):
        import numpy as np

        j = np.arange(21)
        out = np.zeros((frames, 2, 21, 3))
        for h in (0, 1):
            pix = np.stack([(0.3 + 0.4 * h + 0.01 * j) * width, (0.4 + 0.01 * j) * height, np.ones(21)], -1)
            out[:, h] = depth * (pix @ np.linalg.inv(K).T)
        return out

    def __call__(self, frames, K):
        import numpy as np

        T, H, W = frames.shape[:3]
        kp = self.keypoints(K, W, H, T, self.depth)
        valid = np.zeros((T, 2), bool)
        valid[:, 1], valid[::2, 0] = True, True
        kp = np.where(valid[..., None, None], kp, 0.0)
        return {"keypoints": kp, "vertices": kp[:, :, :self.vertices].astype(np.float32), "valid": valid,
                "faces": self.faces()}


#: a frame of the mini corpus's human source (episode 21, frame 42): both hands' 20 joints and wrist poses
#: (position, quaternion w x y z), world frame — what its renderer drew (MediaPipe finds both hands in it, also
#: under +-3 of pixel noise)
POSE_Q = [[-0.0927, -0.0802, 0.0802, 0.0888, 0.0458, 0.2898, 0.5898, 0.3922, 0.0458, -0.2084,
           0.0916, 0.0089, 0.0458, -0.0802, 0.2198, 0.1076, 0.0458, -0.0472, 0.2528, 0.1329],
          [-0.4726, -0.3, -0.2745, -0.3672, 0.0482, -0.35, -0.05, -0.1, 0.0482, -0.35,
           -0.05, -0.1, 0.0482, -0.35, -0.05, -0.1, 0.0482, -0.2462, 0.0538, -0.0201]]
POSE_WRIST = [[0.30838, 0.08056, 0.86341, -0.68441, -0.00183, -0.01418, 0.72896],
              [0.32349, -0.09477, 0.90151, -0.63766, -0.00025, 0.12026, 0.76087]]


def render_two_hands(shifts_m=(0.0,), size: int = 128):
    """The mini corpus's renderer drawing both procedural hands at POSE_Q / POSE_WRIST, each frame with both wrists
    moved by one of ``shifts_m`` (metres, along the world x axis). Returns frames (T, H, W, 3) uint8, the true
    keypoints (T, 2, 21, 3) in the OpenCV camera frame, their pixels (T, 2, 21, 2), and K."""
    import numpy as np

    from gala_exp.batch import SIDES
    from gala_exp.embodiments.procedural_hand import ProceduralHand
    from gala_exp.synth.mini.scenes import HUMAN_CAMERAS, human_scene

    frames, cam_kps, pix = [], [], []
    with human_scene((size, size)) as scene:
        key = HUMAN_CAMERAS[0]
        for shift in shifts_m:
            kps = []
            for h, side in enumerate(SIDES):
                hand = ProceduralHand(side)
                q, pose = np.asarray(POSE_Q[h]), np.asarray(POSE_WRIST[h], float).copy()
                pose[0] += shift
                hand.set_qpos(scene.model, scene.data, q, pose[:3], pose[3:], name_prefix=f"{side}_")
                w, x, y, z = pose[3:] / np.linalg.norm(pose[3:])
                R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                              [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                              [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
                kps.append(hand.keypoints(q, (pose[:3], R)))
            scene.forward()
            frames.append(scene.render(key))
            ext = scene.extrinsics(key)
            cam_kps.append(np.stack([k @ ext[:3, :3].T + ext[:3, 3] for k in kps]))
            pix.append(np.stack([scene.project(key, k)[0] for k in kps]))
        K = scene.intrinsics(key)
    return np.stack(frames), np.stack(cam_kps), np.stack(pix), K
