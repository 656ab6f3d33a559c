"""One source of a data config, opened: what a DataLoader worker reads for a (t, t+k) pair.

A source config is a `mixture.SourceSpec` (name, embodiment, root, weight, frames, cameras, version, state_key,
action_key, fps) plus the keys only the DataModule needs::

    hands:          true | false | null    read the hand sidecar (null: exactly when the embodiment is human)
    state_groups:   [left_arm, ...] | null GR00T modality.json groups that make the batch's `state`, in this order
                                           (null: the whole state vector)
    action_groups:  [left_arm, ...] | null the same for `action`
    privileged_key: observation.environment_state | null
                                           a numeric feature appended to the batch's `state` after the groups,
                                           as one more state key, ``environment`` (the privileged control: the
                                           simulator's object poses; never set for the image-based recipe)
    actions:        true | false           false: the dataset's actions are not read (its action chunk is empty:
                                           in stage 2 the source trains the bridge alone, ``has_action`` false —
                                           another embodiment co-trained without its own action head); default
                                           true
    motion_truth:   meta/procedural_hand_pose.npz | null
                                           human sources only: the true hand poses that made the video (a
                                           renderer's; relative to the root, or absolute), which give the human
                                           pairs a motion target (`motion.human_motion_target`); null: none
                                           (App. B's probe has no human target)

Opening (`PairSource(...)`, in the main process at `setup()`) checks everything a worker would otherwise trip over
mid-epoch and raises one clear error naming the source: a missing root (with where to put it), a Hub id, an unknown
embodiment, a camera, state or action key the dataset lacks (listing what it has), a state width the embodiment
does not accept, a missing hand sidecar. Workers then only read: `PairSource.sample(episode, t, g)` returns small
numpy arrays (decoded, resized frames; state/action rows; joint vectors; hand meshes), never point clouds — those
are made on the model's device (`clouds.CloudBuilder`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gala_exp.batch import SIDES
from gala_exp.data.episodes import EpisodeTable
from gala_exp.data.mixture import SourceSpec
from gala_exp.data.motion import FINGER_DIMS, MOTION_DIM, MOTION_SIDE, human_motion_target, motion_target

__all__ = ["BatchLayout", "PairSource", "SourceConfig", "resize_frames"]

DEFAULT_STATE_KEY = "observation.state"
DEFAULT_ACTION_KEY = "action"
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")
_EXTRA_KEYS = ("hands", "state_groups", "action_groups", "privileged_key", "actions", "motion_truth")
#: the state key a source's ``privileged_key`` feature takes (stage 2's per-key state encoding)
PRIVILEGED_STATE = "environment"


@dataclass(frozen=True)
class SourceConfig:
    """A `SourceSpec` and the DataModule-only keys (module docstring)."""

    spec: SourceSpec
    hands: bool | None = None
    state_groups: tuple[str, ...] | None = None
    action_groups: tuple[str, ...] | None = None
    privileged_key: str | None = None
    actions: bool = True
    motion_truth: str | None = None

    @property
    def name(self) -> str:
        return self.spec.name

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | SourceSpec | SourceConfig, *, name: str | None = None
                    ) -> SourceConfig:
        """From a mapping (dict / DictConfig) with the SourceSpec keys and the extra ones; unknown keys raise."""
        if isinstance(cfg, SourceConfig):
            return cfg
        if isinstance(cfg, SourceSpec):
            return cls(cfg)
        if not isinstance(cfg, Mapping):
            raise ValueError(f"source {name!r}: expected a mapping of source keys, got {type(cfg).__name__}")
        data = {str(k): v for k, v in cfg.items()}
        extra = {k: data.pop(k) for k in _EXTRA_KEYS if k in data}
        known = {f.name for f in fields(SourceSpec)} | set(_EXTRA_KEYS)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"source {data.get('name', name)!r}: unknown keys {unknown}; known keys are "
                             f"{sorted(known)}")
        spec = SourceSpec.from_config(data, name=name)
        hands = extra.get("hands")
        if hands is not None and not isinstance(hands, bool):
            raise ValueError(f"source {spec.name!r}: hands must be true, false or null, got {hands!r}")
        groups = {}
        for key in ("state_groups", "action_groups"):
            value = extra.get(key)
            if value is None:
                groups[key] = None
            elif isinstance(value, str) or not isinstance(value, Sequence) or not all(
                    isinstance(g, str) for g in value) or not value:
                raise ValueError(f"source {spec.name!r}: {key} must be a non-empty list of modality group names, "
                                 f"got {value!r}")
            else:
                groups[key] = tuple(value)
        privileged = extra.get("privileged_key")
        if privileged is not None and (not isinstance(privileged, str) or not privileged):
            raise ValueError(f"source {spec.name!r}: privileged_key must be a feature name or null, got {privileged!r}")
        actions = extra.get("actions", True)
        if actions is None:
            actions = True
        if not isinstance(actions, bool):
            raise ValueError(f"source {spec.name!r}: actions must be true or false, got {actions!r}")
        if not actions and groups["action_groups"] is not None:
            raise ValueError(f"source {spec.name!r}: action_groups {list(groups['action_groups'])} name actions the "
                             "source does not read (actions: false)")
        truth = extra.get("motion_truth")
        if truth is not None and (not isinstance(truth, str) or not truth):
            raise ValueError(f"source {spec.name!r}: motion_truth must be a file path or null, got {truth!r}")
        return cls(spec, hands=hands, privileged_key=privileged, actions=actions, motion_truth=truth, **groups)


@dataclass(frozen=True)
class BatchLayout:
    """The padded widths every sample of a DataModule shares.

    image_size (H, W); num_views V; state_dim S; native_dim Jn; action_dim A; action_horizon (16);
    joint_dim J (max robot joint vector per hand over the sources, >= 1); vertex_dim (max hand-mesh vertex count
    over the human sources, >= 1); arm_dim Ja (max arm joint vector per hand over the arm sources, >= 1).
    """

    image_size: tuple[int, int]
    num_views: int
    state_dim: int
    native_dim: int
    action_dim: int
    action_horizon: int
    joint_dim: int = 1
    vertex_dim: int = 1
    arm_dim: int = 1


def resize_frames(frames: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(T, h, w, 3) uint8 -> (T, 3, H, W) uint8, bilinear with antialiasing (*reading*: the frame is stretched to
    H x W, no crop, so every pixel of the camera stays in view)."""
    x = torch.from_numpy(np.ascontiguousarray(frames)).permute(0, 3, 1, 2)
    if tuple(x.shape[-2:]) != tuple(size):
        x = torch.nn.functional.interpolate(x.float(), size=tuple(size), mode="bilinear", antialias=True,
                                            align_corners=False)
        x = x.round_().clamp_(0, 255).to(torch.uint8)
    return x.contiguous().numpy()


def _missing_root_message(name: str, root: Path | None) -> str:
    if root is None:
        return (f"source {name!r} has no root: set data.sources.{name}.root=/path/to/the/dataset (a folder holding "
                f"meta/info.json); the embedded mini corpus needs none: data=mini builds it on first use")
    return (f"source {name!r}: dataset root {root} does not exist. Put the LeRobot dataset there (the folder "
            f"holding meta/info.json) or point data.sources.{name}.root at it; or train on the embedded corpus "
            f"with data=mini, which is built on first use")


class PairSource:
    """An opened source: validated metadata in the main process, reads in the workers.

    Args:
        cfg: the source's config.
        dataset_id: its position in the DataModule's source list (the batch's `dataset` id).
        embodiment_id: its embodiment's position in the DataModule's embodiment vocabulary.

    Attributes:
        name, spec, embodiment (registry entry), kind, reader (`LeRobotSource`), hands (`HandSidecar` | None),
        cameras {full video key: view slot}, state_key / action_key (None when absent), raw_state_dim,
        state_index / action_index (column indices into the raw vectors), joint_dims {side: J} (robots),
        native_dims {side: Jn}, full_pose (the state records wrist poses), table (`EpisodeTable`).
    """

    def __init__(self, cfg: SourceConfig, *, dataset_id: int, embodiment_id: int) -> None:
        from gala_exp import embodiments
        from gala_exp.lerobot import open_dataset

        spec = cfg.spec
        self.cfg, self.spec, self.name = cfg, spec, spec.name
        self.dataset_id, self.embodiment_id = int(dataset_id), int(embodiment_id)
        try:
            self.embodiment = embodiments.get(spec.embodiment)
        except KeyError as err:
            raise KeyError(f"source {self.name!r}: {err.args[0]}") from None
        self.kind = self.embodiment.kind

        root = spec.root
        if root is None or not Path(root).exists():
            raw = None if root is None else str(root)
            if raw is not None and _HUB_ID.match(raw) and not raw.startswith((".", "/", "~")):
                raise ValueError(
                    f"source {self.name!r}: root {raw!r} looks like a Hugging Face Hub id; gala_exp reads local "
                    f"copies only (no network). Download it, e.g. `huggingface-cli download --repo-type dataset "
                    f"{raw} --local-dir <dir>`, and set data.sources.{self.name}.root=<dir>")
            raise FileNotFoundError(_missing_root_message(self.name, None if root is None else Path(root)))
        try:
            self.reader = open_dataset(root, video_keys=list(spec.cameras))
        except KeyError as err:
            raise KeyError(f"source {self.name!r}: camera {err.args[0]}") from None
        reader = self.reader
        # reader.video_keys keeps the configured order, with GR00T short names resolved to full keys
        self.cameras = {full: slot for full, slot in zip(reader.video_keys, spec.cameras.values())}
        if spec.fps is not None and not math.isclose(spec.fps, reader.fps, rel_tol=1e-6):
            raise ValueError(f"source {self.name!r}: configured fps {spec.fps:g} but {reader.root} records "
                             f"{reader.fps:g}")
        if spec.version is not None and spec.version != reader.version:
            raise ValueError(f"source {self.name!r}: configured version {spec.version} but {reader.root} is "
                             f"{reader.version}")

        numeric = [k for k, f in reader.features.items() if f.get("dtype") not in ("video", "image", "string")]
        self.state_key = self._feature_key(spec.state_key, DEFAULT_STATE_KEY, numeric, "state_key",
                                           required=self.kind != "human")
        self.action_key = None if not cfg.actions else self._feature_key(
            spec.action_key, DEFAULT_ACTION_KEY, numeric, "action_key", required=False)
        self.raw_state_dim = self._width(self.state_key)
        self.raw_action_dim = self._width(self.action_key)
        self.state_groups, self.action_groups = cfg.state_groups, cfg.action_groups
        self.state_index = self._group_index(cfg.state_groups, "state", self.state_key, self.raw_state_dim)
        self.privileged_key = (None if cfg.privileged_key is None else
                               self._feature_key(cfg.privileged_key, None, numeric, "privileged_key", required=True))
        self.privileged_dim = self._width(self.privileged_key)
        self.action_index = self._group_index(cfg.action_groups, "action", self.action_key, self.raw_action_dim)

        self.joint_dims: dict[str, int] = {}
        self.native_dims: dict[str, int] = {}
        self._wrist_pose = None
        if self.kind != "human":
            if self.raw_state_dim not in self.embodiment.state_dims:
                raise ValueError(
                    f"source {self.name!r}: {self.state_key!r} has {self.raw_state_dim} dims, but embodiment "
                    f"{self.embodiment.name!r} accepts {list(self.embodiment.state_dims)} "
                    f"({self.embodiment.state_layout})")
            zero = torch.zeros(1, self.raw_state_dim)
            self.joint_dims = {s: int(q.shape[-1]) for s, q in self.embodiment.state_to_joints(zero).items()}
            self.native_dims = {s: int(q.shape[-1]) for s, q in self.embodiment.native(zero).items()}
            self._wrist_pose = self._wrist_pose_of(self.embodiment)
        self.full_pose = self._wrist_pose is not None
        #: where the collated ``wrist_pose`` comes from (``Embodiment.wrist_pose_source``): "state" (full pose),
        #: "arm" (FK of the recorded arm joints, for the hand-motion variant only: not the probe's target),
        #: "keypoints" (humans: the CloudBuilder's palm frames) or None (unknown; ``wrist_pose_mask`` false)
        self.wrist_source = self.embodiment.wrist_pose_source(None if self.kind == "human" else self.raw_state_dim)
        #: {side: J_arm} of an arm source: the raw arm joints it ships (``arm_joints``) for the on-device FK
        self.arm_dims: dict[str, int] = {}
        if self.wrist_source == "arm":
            self.arm_dims = {s: int(q.shape[-1]) for s, q in self.embodiment.arm_joints(zero).items()}

        want_hands = cfg.hands if cfg.hands is not None else self.kind == "human"
        self.hands = None
        if self.kind == "human" and not want_hands:
            raise ValueError(f"source {self.name!r}: embodiment human_hand needs the hand sidecar (hands: true)")
        if want_hands:
            from gala_exp.lerobot.hands import HandSidecar

            try:
                self.hands = HandSidecar(reader.root)
            except FileNotFoundError as err:
                raise FileNotFoundError(
                    f"source {self.name!r}: {err}. Human-video sources need the hand reconstruction sidecar "
                    f"(hands/info.json + one npz per episode, see gala_exp.lerobot.hands); run the reconstructor "
                    f"over the dataset first") from None
        self.num_vertices = 0 if self.hands is None else int(self.hands.num_vertices)

        eps = reader.episodes
        self.table = EpisodeTable.from_task_lists(
            self.name, reader.fps, [e.length for e in eps], [list(e.tasks) or [""] for e in eps],
            episode_index=[e.episode_index for e in eps],
            task_vocab=self._task_vocab(eps),
        )
        rows = {int(e): i for i, e in enumerate(self.table.episode_index)}
        self._task_of = {e.episode_index: int(self.table.task_index[rows[e.episode_index]]) for e in eps}
        self._language = {e.episode_index: (e.tasks[0] if e.tasks else "") for e in eps}
        self.truth = self._load_truth(cfg.motion_truth, eps)
        #: the names of the true poses' joints (the procedural hand's), when there are true poses
        self.truth_joints: tuple[str, ...] = ()
        if self.truth is not None:
            from gala_exp.embodiments.procedural_hand import JOINT_NAMES

            self.truth_joints = JOINT_NAMES

    def _load_truth(self, path: str | None, eps) -> dict[int, tuple[np.ndarray, np.ndarray]] | None:
        """``motion_truth``'s poses, {episode: (joints (T, 2, 20), wrist_pose (T, 2, 7))} (module docstring), checked
        against every episode here, or None."""
        if path is None:
            return None
        from gala_exp.embodiments.procedural_hand import JOINT_NAMES

        if self.kind != "human":
            raise ValueError(f"source {self.name!r}: motion_truth is for human sources; {self.embodiment.name!r} "
                             "has its target in its state")
        file = Path(path) if Path(path).is_absolute() else Path(self.reader.root) / path
        if not file.is_file():
            raise FileNotFoundError(f"source {self.name!r}: motion_truth {file} is missing")
        out = {}
        with np.load(file) as z:
            for e in eps:
                key = f"episode_{e.episode_index:06d}"
                if f"{key}/joints" not in z or f"{key}/wrist_pose" not in z:
                    raise KeyError(f"source {self.name!r}: motion_truth {file} has no {key}/joints and "
                                   f"{key}/wrist_pose")
                q, p = np.asarray(z[f"{key}/joints"]), np.asarray(z[f"{key}/wrist_pose"])
                if q.shape != (e.length, 2, len(JOINT_NAMES)) or p.shape != (e.length, 2, 7):
                    raise ValueError(f"source {self.name!r}: motion_truth {file}: {key} has joints {q.shape} and "
                                     f"wrist_pose {p.shape}, but the episode has {e.length} frames: expected "
                                     f"({e.length}, 2, {len(JOINT_NAMES)}) and ({e.length}, 2, 7)")
                out[int(e.episode_index)] = (q, p)
        return out

    # ------------------------------------------------------------------------------------------------ validation
    def _feature_key(self, configured, default, numeric, what, *, required) -> str | None:
        if configured is not None:
            if configured not in numeric:
                raise KeyError(f"source {self.name!r}: {what} {configured!r} is not a numeric feature of "
                               f"{self.reader.root}; available: {numeric}")
            return configured
        if default in numeric:
            return default
        if required:
            raise KeyError(f"source {self.name!r}: no {default!r} feature in {self.reader.root} (embodiment "
                           f"{self.embodiment.name!r} needs a state); set data.sources.{self.name}.{what} to one of "
                           f"{numeric}")
        return None

    def _width(self, key: str | None) -> int:
        if key is None:
            return 0
        shape = self.reader.features[key].get("shape") or [1]
        return int(np.prod(shape))

    def group_keys(self, kind: str) -> list[tuple[str, int]] | None:
        """(group, width) of the configured ``state_groups`` / ``action_groups`` (``kind``), in order, from
        meta/modality.json; None when the source takes the whole vector (no groups configured)."""
        groups = self.state_groups if kind == "state" else self.action_groups
        if groups is None:
            return None
        table = self.reader.modality[kind]
        keys = [(str(g), int(table[g]["end"]) - int(table[g]["start"])) for g in groups]
        if kind == "state" and self.privileged_key is not None:
            keys.append((PRIVILEGED_STATE, self.privileged_dim))
        return keys

    def _group_index(self, groups, kind: str, key: str | None, width: int) -> np.ndarray:
        if groups is None:
            return np.arange(width, dtype=np.int64)
        if key is None:
            raise KeyError(f"source {self.name!r}: {kind}_groups {list(groups)} given but the dataset has no "
                           f"{kind} feature")
        modality = self.reader.modality
        if not modality or kind not in modality:
            raise KeyError(f"source {self.name!r}: {kind}_groups {list(groups)} need GR00T's meta/modality.json "
                           f"with a {kind!r} entry; {self.reader.root} has "
                           f"{'none' if not modality else list(modality)}")
        table = modality[kind]
        missing = [g for g in groups if g not in table]
        if missing:
            raise KeyError(f"source {self.name!r}: {kind} groups {missing} are not in meta/modality.json; "
                           f"available: {list(table)}")
        idx = np.concatenate([np.arange(int(table[g]["start"]), int(table[g]["end"])) for g in groups])
        if idx.size and idx.max() >= width:
            raise ValueError(f"source {self.name!r}: modality {kind} groups {list(groups)} reach column "
                             f"{idx.max()} of a {width}-d {key!r}")
        return idx.astype(np.int64)

    def _task_vocab(self, eps) -> dict[str, int]:
        vocab = {str(s): int(i) for i, s in self.reader.tasks.items()}
        if any(not e.tasks for e in eps):
            vocab.setdefault("", max(vocab.values(), default=-1) + 1)
        return vocab

    def check_layout(self, layout: BatchLayout, *, need_action: bool = False) -> None:
        """Raise a clear ValueError where this source does not fit the configured padded widths."""
        if len(self.state_index) + self.privileged_dim > layout.state_dim:
            extra = f" ({self.privileged_dim} of them privileged)" if self.privileged_dim else ""
            raise ValueError(f"source {self.name!r}: state has {len(self.state_index) + self.privileged_dim} dims > "
                             f"state_dim {layout.state_dim}{extra}; raise data.state_dim or pick state_groups")
        if len(self.action_index) > layout.action_dim:
            raise ValueError(f"source {self.name!r}: action has {len(self.action_index)} dims > action_dim "
                             f"{layout.action_dim}; raise data.action_dim or pick action_groups")
        if need_action and self.action_key is None and self.cfg.actions:
            raise KeyError(f"source {self.name!r}: stage 2 needs actions but {self.reader.root} has no "
                           f"{DEFAULT_ACTION_KEY!r} feature; set data.sources.{self.name}.action_key, or "
                           f"data.sources.{self.name}.actions=false to train the bridge alone on it")
        for side, n in self.native_dims.items():
            if n > layout.native_dim:
                raise ValueError(f"source {self.name!r}: {side} native joint vector has {n} dims > native_dim "
                                 f"{layout.native_dim}")
        finger = (max(self.native_dims.values(), default=0) if self.full_pose
                  else sum(self.native_dims.values()))
        if finger > FINGER_DIMS:
            raise ValueError(f"source {self.name!r}: its motion target would have {finger} finger dims "
                             f"({self.native_dims}), the probe target holds {FINGER_DIMS}")
        bad = [s for s, slot in self.cameras.items() if slot >= layout.num_views]
        if bad:
            raise ValueError(f"source {self.name!r}: cameras {bad} map to view slots {[self.cameras[b] for b in bad]}"
                             f" but num_views is {layout.num_views}")

    # ------------------------------------------------------------------------------------------------ reading
    def task_of(self, episode: int) -> int:
        return self._task_of[int(episode)]

    def language_of(self, episode: int) -> str:
        return self._language[int(episode)]

    #: a `frame_cache.FrameCache` of this source's cameras, set by the DataModule when `frame_cache` is on
    frame_cache = None

    def camera_frames(self, episode: int, frame_indices, key: str, size: tuple[int, int]) -> np.ndarray:
        """(T, 3, H, W) uint8 frames of camera `key`: from the frame cache when one of this size is attached (the
        same values), else decoded and resized."""
        cache = self.frame_cache
        if cache is not None and cache.image_size == tuple(size):
            return cache.frames(episode, frame_indices, key)
        return resize_frames(self.reader.get_video_frames(episode, frame_indices, key), size)

    def sample(self, episode: int, t: int, g: int, layout: BatchLayout) -> dict[str, Any]:
        """Everything of pair (episode, t, g) the batch needs, as numpy arrays (see `collate.SAMPLE_KEYS`)."""
        H, W = layout.image_size
        V, S, A, Jn = layout.num_views, layout.state_dim, layout.action_dim, layout.native_dim
        out: dict[str, Any] = {}

        image = np.zeros((2, V, 3, H, W), dtype=np.uint8)
        image_mask = np.zeros(V, dtype=bool)
        for key, slot in self.cameras.items():
            image[:, slot] = self.camera_frames(episode, [t, g], key, (H, W))
            image_mask[slot] = True
        out["image"], out["image_mask"] = image, image_mask

        length = self.reader.episode(episode).length
        horizon = layout.action_horizon
        chunk = np.minimum(np.arange(t, t + horizon), length - 1)
        keys = [k for k in (self.state_key, self.action_key, self.privileged_key) if k is not None]
        rows = self.reader.get_frames(episode, np.concatenate([[t, g], chunk]), keys) if keys else {}

        state = np.zeros(S, dtype=np.float32)
        state_mask = np.zeros(S, dtype=bool)
        raw_state = None
        if self.state_key is not None:
            raw_state = np.asarray(rows[self.state_key], dtype=np.float64).reshape(len(chunk) + 2, -1)[:2]
            s = raw_state[0, self.state_index]
            ok = np.isfinite(s)
            if self.privileged_key is not None:  # the frame's privileged vector, after the groups
                p = np.asarray(rows[self.privileged_key], dtype=np.float64).reshape(len(chunk) + 2, -1)[0]
                s = np.concatenate([s, p])
                ok = np.isfinite(s)
            state[: s.shape[0]] = np.where(ok, s, 0.0)
            state_mask[: s.shape[0]] = ok
        out["state"], out["state_mask"] = state, state_mask

        action = np.zeros((horizon, A), dtype=np.float32)
        action_mask = np.zeros((horizon, A), dtype=bool)
        if self.action_key is not None:
            a = np.asarray(rows[self.action_key], dtype=np.float64).reshape(len(chunk) + 2, -1)[2:]
            a = a[:, self.action_index]
            ok = np.isfinite(a) & (np.arange(t, t + horizon) < length)[:, None]  # past the end: repeated, masked
            action[:, : a.shape[1]] = np.where(ok, a, 0.0)
            action_mask[:, : a.shape[1]] = ok
        out["action"], out["action_mask"] = action, action_mask

        joints = np.zeros((2, 2, layout.joint_dim), dtype=np.float32)
        joints_mask = np.zeros((2, 2), dtype=bool)
        native = np.zeros((2, 2, Jn), dtype=np.float32)
        native_mask = np.zeros((2, 2), dtype=bool)
        wrist = np.tile(np.eye(4, dtype=np.float32), (2, 2, 1, 1))
        wrist_mask = np.zeros((2, 2), dtype=bool)
        arm = np.zeros((2, 2, layout.arm_dim), dtype=np.float64)
        arm_mask = np.zeros((2, 2), dtype=bool)
        target = np.zeros(MOTION_DIM, dtype=np.float32)
        motion_mask = np.zeros(3, dtype=bool)
        dim_mask = np.zeros(MOTION_DIM, dtype=bool)
        if raw_state is not None and self.kind != "human":
            finite = np.isfinite(raw_state).all(axis=1)  # (2,) per frame
            st = torch.from_numpy(np.where(np.isfinite(raw_state), raw_state, 0.0)).float()
            for side, q in self.embodiment.state_to_joints(st).items():
                h = SIDES.index(side)
                joints[:, h, : q.shape[1]] = q.numpy()
                joints_mask[:, h] = finite
            nat = self.embodiment.native(st)
            for side, q in nat.items():
                h = SIDES.index(side)
                native[:, h, : q.shape[1]] = q.numpy()
                native_mask[:, h] = finite
            poses = None
            if self._wrist_pose is not None:  # the recorded wrist pose (full-pose sources)
                poses = self._wrist_pose(st)
                for side, (R, p) in poses.items():
                    h = SIDES.index(side)
                    wrist[:, h, :3, :3] = R.numpy()
                    wrist[:, h, :3, 3] = p.numpy()
                    wrist_mask[:, h] = finite
            if self.wrist_source == "arm":  # the raw arm joints (float64); their FK runs batched on the device
                raw = torch.from_numpy(np.where(np.isfinite(raw_state), raw_state, 0.0))
                for side, q in self.embodiment.arm_joints(raw).items():
                    h = SIDES.index(side)
                    arm[:, h, : q.shape[1]] = q.numpy()
                    arm_mask[:, h] = finite
            if finite.all():
                first = {s: q[:1] for s, q in nat.items()}
                second = {s: q[1:] for s, q in nat.items()}
                pt = None if poses is None else {s: (R[:1], p[:1]) for s, (R, p) in poses.items()}
                pg = None if poses is None else {s: (R[1:], p[1:]) for s, (R, p) in poses.items()}
                y, bm, dm = motion_target(first, second, pt, pg)
                target, motion_mask, dim_mask = y[0].numpy(), bm[0].numpy(), dm[0].numpy()
        elif self.truth is not None:  # a human pair's target from the true poses (motion_truth)
            q, p = self.truth[int(episode)]
            h = SIDES.index(MOTION_SIDE)
            y, bm, dm = human_motion_target(q[[t], h], q[[g], h], p[[t], h], p[[g], h], self.truth_joints)
            target, motion_mask, dim_mask = y[0].numpy(), bm[0].numpy(), dm[0].numpy()
        joints[~joints_mask] = 0.0
        native[~native_mask] = 0.0
        out.update(joints=joints, joints_mask=joints_mask, native=native, native_mask=native_mask,
                   wrist_pose=wrist, wrist_pose_mask=wrist_mask, arm_joints=arm, arm_joints_mask=arm_mask,
                   motion_target=target, motion_mask=motion_mask,
                   motion_dim_mask=dim_mask)

        verts = np.zeros((2, 2, layout.vertex_dim, 3), dtype=np.float32)
        kps = np.zeros((2, 2, 21, 3), dtype=np.float32)
        valid = np.zeros((2, 2), dtype=bool)
        if self.hands is not None:
            hd = self.hands.frames(episode, [t, g])
            verts[:, :, : self.num_vertices] = hd["vertices"]
            kps[:] = hd["keypoints"]
            valid[:] = hd["valid"]
        out.update(hand_vertices=verts, hand_keypoints=kps, hand_valid=valid)

        out.update(embodiment=self.embodiment_id, dataset=self.dataset_id, episode=int(episode), frame=int(t),
                   task=self.task_of(episode), language=self.language_of(episode))
        return out

    def __getstate__(self) -> dict:
        # Registry entries hold closures (not picklable); spawned DataLoader workers look them up again.
        state = self.__dict__.copy()
        state["embodiment"] = None
        state["_wrist_pose"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        from gala_exp import embodiments

        self.__dict__.update(state)
        self.embodiment = embodiments.get(self.spec.embodiment)
        if self.kind != "human":
            self._wrist_pose = self._wrist_pose_of(self.embodiment)

    def _wrist_pose_of(self, emb):
        """``emb.wrist_pose`` where this source's state width records the wrist pose (a full-pose source), else None."""
        return emb.wrist_pose if emb.has_wrist_pose(self.raw_state_dim) else None

    def __repr__(self) -> str:
        return (f"PairSource({self.name!r}, embodiment={self.embodiment.name!r}, root={str(self.reader.root)!r}, "
                f"episodes={self.table.num_episodes}, cameras={self.cameras})")
