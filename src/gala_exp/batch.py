"""The batch contract shared by data, models and evaluation (docs/design.md §3).

It sits below every package of gala_exp: it imports nothing of the project, so `models/` and `eval/` can depend on
it without depending on `data/`.

Two stages of one batch, both plain dicts at runtime (B = batch, leading axis of every tensor)::

    worker samples ──collate──> SampleBatch (CPU: joint vectors, hand meshes; no clouds)
        ──GalaDataModule.on_after_batch_transfer (model's device: FK, mesh sampling, augmentation)──> Batch

The two are `TypedDict`s, not dataclasses: Lightning moves, pins and hooks dict batches between devices as they are
(`apply_to_collection` on a Mapping), the DataLoader's collate and `on_after_batch_transfer` return dicts, models
and tests read and build batches by key (a model may take a partial batch: only the keys its variant reads), and a
type checker still checks every key and value against the declarations below. The declarations are the single
source of the key names: `SAMPLE_KEYS`, `BATCH_KEYS` and `ID_KEYS` are read from them.

Axes: ``start|goal`` (:data:`FRAMES`), ``left|right`` (:data:`SIDES`), V camera view slots, N points per cloud,
K = 11 keypoint slots (wrist, 5 MCP-level joints, 5 fingertips), J / Jn joint widths (padded), S state width, A
action width, 16 action steps. Missing inputs are zeros with a false mask, never NaN.
"""

from __future__ import annotations

from typing import NotRequired, TypedDict

from torch import Tensor

__all__ = ["BATCH_KEYS", "FRAMES", "ID_KEYS", "SAMPLE_KEYS", "SIDES", "Batch", "SampleBatch"]

#: Hand slot order of every per-hand tensor (axis "left|right" in the shapes below), of the embodiment registry's
#: sides and of the probe's streams.
SIDES: tuple[str, str] = ("left", "right")
#: Frame order of every per-frame tensor (axis "start|goal"): the pair (t, t+k).
FRAMES: tuple[str, str] = ("start", "goal")


class SampleBatch(TypedDict):
    """The collated CPU batch (`gala_exp.data.collate.collate`), before the on-device geometry.

    Joint vectors and meshes, never clouds: workers stay free of FK and mesh sampling, which the device does for the
    whole batch at once (docs/design.md §4).

    - ``image`` (B, 2, V, 3, H, W) uint8 — (start|goal, view slot, RGB); ``image_mask`` (B, V) bool
    - ``joints`` (B, 2, 2, J) float32 — robots' model joints (start|goal, left|right); ``joints_mask`` (B, 2, 2) bool
    - ``hand_vertices`` (B, 2, 2, Vmax, 3) float32 — humans' mesh vertices, metres (padded to the widest topology)
    - ``hand_keypoints`` (B, 2, 2, 21, 3) float32 — OpenPose order, metres; ``hand_valid`` (B, 2, 2) bool
    - ``wrist_pose`` (B, 2, 2, 4, 4) float32 — the hand's root frame in the recording frame, from the state
      (full-pose sources only); identity elsewhere; ``wrist_pose_mask`` (B, 2, 2) bool
    - ``arm_joints`` (B, 2, 2, Ja) float64 — the raw arm joints of arm sources (GR-1, Panda, DROID's Robotiq:
      ``Embodiment.wrist_pose_source`` "arm"), in the arm chain's order, padded; ``arm_joints_mask`` (B, 2, 2) bool.
      Their FK (the wrist pose in the arm's base frame) runs on the device for the whole batch, only where
      ``keypoints_in_start`` is built (`data.clouds`); float64, as the state is read
    - ``state`` (B, S) float32 — at t, padded; ``state_mask`` (B, S) bool
    - ``native`` (B, 2, 2, Jn) float32 — embodiment-native joint vector per hand; ``native_mask`` (B, 2, 2) bool
    - ``action`` (B, 16, A) float32 — absolute, t .. t+15; ``action_mask`` (B, 16, A) bool
    - ``motion_target`` (B, 18) float32 — probe target [dp 0:3 | dr 3:6 | dq_finger 6:18] in the start wrist frame;
      ``motion_mask`` (B, 3) bool per block; ``motion_dim_mask`` (B, 18) bool per dimension
    - ``embodiment``, ``dataset``, ``episode``, ``frame``, ``task`` (B,) int64 — identity (:data:`ID_KEYS`)
    - ``language`` list[str] of length B — the task instruction
    """

    image: Tensor
    image_mask: Tensor
    joints: Tensor
    joints_mask: Tensor
    hand_vertices: Tensor
    hand_keypoints: Tensor
    hand_valid: Tensor
    wrist_pose: Tensor
    wrist_pose_mask: Tensor
    arm_joints: Tensor
    arm_joints_mask: Tensor
    state: Tensor
    state_mask: Tensor
    native: Tensor
    native_mask: Tensor
    action: Tensor
    action_mask: Tensor
    motion_target: Tensor
    motion_mask: Tensor
    motion_dim_mask: Tensor
    embodiment: Tensor
    dataset: Tensor
    episode: Tensor
    frame: Tensor
    task: Tensor
    language: list[str]


class Batch(TypedDict):
    """The docs/design.md §3 contract a model receives (`GalaDataModule.make_geometry`, on the model's device).

    - ``image`` (B, 2, V, 3, H, W) uint8 — (start|goal, view slot, RGB), resized to the config's H x W;
      ``image_mask`` (B, V) bool — the view slot holds a camera (empty slots are zeros)
    - ``points`` (B, 2, 2, N, 3) float32 — (start|goal, left|right, point, xyz), wrist/root-centred canonical frame,
      metres x ``point_scale``; ``points_mask`` (B, 2, 2) bool — validity m_t^h; invalid hands are all-zero clouds
    - ``keypoints`` (B, 2, 2, K, 3) float32 — wrist, MCPs, fingertips in the clouds' frame (hand-motion variant);
      ``keypoints_mask`` (B, 2, 2) bool; ``keypoints_slot_mask`` (B, 2, 2, K) bool — which slots the hand has
      (a gripper has no fingertips; not in docs/design.md §3's table)
    - ``keypoints_in_start`` (B, 2, 2, K, 3) float32 — both frames' keypoints in the START frame's wrist frame
      (the goal's wrist slot is the wrist displacement; the hand-motion variant's input, `data.clouds`);
      ``keypoints_in_start_slot_mask`` (B, 2, 2, K) bool — as ``keypoints_slot_mask``, and the goal's wrist slot
      false where a wrist pose is unknown (the goal then keeps its own-frame keypoints; not in docs/design.md §3's
      table). Built only when asked for (``GalaDataModule(keypoint_frame="start")``, set from
      ``model.geometry.keypoint_frame`` by the data configs): the only consumer is the hand-motion variant, and only it
      pays for the arm FK; absent from the batch otherwise
    - ``native`` (B, 2, 2, Jn) float32 — embodiment-native joint vector per hand, padded (native-kinematics
      variant); ``native_mask`` (B, 2, 2) bool
    - ``state`` (B, S) float32 — proprioception at t, padded (the probe reads its 21-d prefix); ``state_mask``
      (B, S) bool
    - ``motion_target`` (B, 18) float32 — probe target [dp | dr | dq_finger]; ``motion_mask`` (B, 3) bool per block;
      ``motion_dim_mask`` (B, 18) bool per dimension (not in docs/design.md §3's table)
    - ``action`` (B, 16, A) float32 + ``action_mask`` (B, 16, A) bool — the stage-2 action chunk (docs/design.md §10)
    - ``embodiment``, ``dataset``, ``episode``, ``frame``, ``task`` (B,) int64 — identity, for balancing, splits
      and audits (:data:`ID_KEYS`)
    - ``language`` list[str] of length B — the task instruction
    """

    image: Tensor
    image_mask: Tensor
    points: Tensor
    points_mask: Tensor
    keypoints: Tensor
    keypoints_mask: Tensor
    keypoints_slot_mask: Tensor
    keypoints_in_start: NotRequired[Tensor]
    keypoints_in_start_slot_mask: NotRequired[Tensor]
    native: Tensor
    native_mask: Tensor
    state: Tensor
    state_mask: Tensor
    motion_target: Tensor
    motion_mask: Tensor
    motion_dim_mask: Tensor
    action: Tensor
    action_mask: Tensor
    embodiment: Tensor
    dataset: Tensor
    episode: Tensor
    frame: Tensor
    task: Tensor
    language: list[str]


#: (B,) int64 identity keys of both stages, in this order.
ID_KEYS: tuple[str, ...] = ("embodiment", "dataset", "episode", "frame", "task")
#: Keys of `SampleBatch` (every worker sample carries exactly these), in declaration order.
SAMPLE_KEYS: tuple[str, ...] = tuple(SampleBatch.__annotations__)
#: Keys of `Batch`, in declaration order (the order `make_geometry` returns them in).
BATCH_KEYS: tuple[str, ...] = tuple(Batch.__annotations__)
