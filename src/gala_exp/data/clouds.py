"""On-device point clouds: the collated CPU batch (`collate`) -> the docs/design.md §3 batch contract.

Runs in `GalaDataModule.on_after_batch_transfer`, on whatever device the batch is on::

    robots  joints (B,2,2,J) ─ per embodiment present, per side ─> EndEffector.point_cloud: FK of a bank of
            bank_oversample x N points (eq. 17, on the device, cached here) and a fresh uniform subset of N of them
            per frame (App. A-b "resample the resulting set") ─> canonical_rotation[side], axis convention
            ─> x point_scale
    humans  hand_vertices + hand_keypoints ─ per source topology ─> human_hand.point_cloud_from_mesh (canonicalise
            by eq. 16, area-weighted sampling of N points) ─> x point_scale
    both    keypoints (K = 11, `keypoints`) in the same frame; PairAugment on training batches only, one transform
            per (sample, hand) shared by start and goal and by the keypoints; invalid hands all zero, masks false.

Frames (docs/design.md §3, *reading*, `pair_frame`):
    "own"   each frame's cloud in that frame's own wrist/root frame (default).
    "start" the goal in the start's frame. Humans: the goal mesh canonicalised with the start's palm frame. Robots:
            goal root-frame points mapped through the recorded wrist poses, ``x_s = R_t^T (R_g x + p_g - p_t)``
            (*reading*: the state's wrist pose is the pose of the end effector's root frame); only full-pose
            sources have them (`Embodiment.has_wrist_pose`), others raise at setup.

Keypoints in the start frame (``keypoints_in_start``, the hand-motion variant's input; whatever ``pair_frame`` is):
    both frames' keypoints in the START frame's wrist frame, so the goal's wrist slot is the wrist's displacement
    and its other slots carry the wrist motion too. Frame 0 is the start's own-frame keypoints. Frame 1: humans,
    the goal canonicalised with the start's palm frame (eq. 16 on the sidecar keypoints, in the camera frame:
    *reading*, an egocentric camera's own motion is part of it); robots, ``x_s = R_t^T (R_g x + p_g - p_t)`` with
    the collated ``wrist_pose`` on full-pose sources (the state's), and on arm sources the FK of the collated
    ``arm_joints`` (``Embodiment.wrist_pose_source`` "arm"), run here for the whole batch: one call of each arm
    chain per embodiment and side, float64, rounded to float32 as the collated poses are. Where the wrist pose of
    either frame is unknown (xhand's 12-/18-d layouts, an embodiment without an arm model), the goal keeps its
    own-frame keypoints (finger articulation needs no wrist pose) and its wrist slot is masked in
    ``keypoints_in_start_slot_mask``: what depends on the wrist pose is
    never presented as "no motion". Augmented with the same transform as the clouds. Built only with
    ``keypoints_in_start=True`` (the hand-motion variant: ``GalaDataModule(keypoint_frame="start")``); otherwise
    neither it nor the arm FK is computed and its two keys are absent from the output.

Output keys (B = batch, N = num_points, K = 11, the rest as collated):
    image (B,2,V,3,H,W) uint8, image_mask (B,V) bool,
    points (B,2,2,N,3) float32, points_mask (B,2,2) bool,
    keypoints (B,2,2,K,3) float32, keypoints_mask (B,2,2) bool, keypoints_slot_mask (B,2,2,K) bool (addition),
    keypoints_in_start (B,2,2,K,3) float32 + keypoints_in_start_slot_mask (B,2,2,K) bool (addition; when built),
    native (B,2,2,Jn) + native_mask (B,2,2), state (B,S) + state_mask (B,S),
    motion_target (B,18) + motion_mask (B,3) + motion_dim_mask (B,18) (addition),
    action (B,16,A) + action_mask (B,16,A) (stage 2, docs/design.md §10),
    embodiment, dataset, episode, frame, task (B,) int64, language list[str].
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from gala_exp.batch import SIDES
from gala_exp.data.keypoints import RobotKeypoints
from gala_exp.embodiments.keypoints import HUMAN_KEYPOINT_INDICES, NUM_KEYPOINT_SLOTS
from gala_exp.geometry.augment import PairAugment
from gala_exp.geometry.end_effector import BANK_OVERSAMPLE, DRAWS
from gala_exp.geometry.hand import AXIS_CONVENTION, canonicalize

__all__ = ["CONTRACT_KEYS", "INTERMEDIATE_KEYS", "PAIR_FRAMES", "CloudBuilder"]

PAIR_FRAMES = ("own", "start")
INTERMEDIATE_KEYS = ("joints", "joints_mask", "hand_vertices", "hand_keypoints", "hand_valid", "wrist_pose",
                     "wrist_pose_mask")
#: intermediate keys a batch may lack (hand-built batches): no arm joints shipped, so no arm FK
OPTIONAL_INTERMEDIATE_KEYS = ("arm_joints", "arm_joints_mask")
#: the output keys present only when ``keypoints_in_start`` is built
IN_START_KEYS = ("keypoints_in_start", "keypoints_in_start_slot_mask")
CONTRACT_KEYS = (
    "image", "image_mask", "points", "points_mask", "keypoints", "keypoints_mask", "keypoints_slot_mask",
    "keypoints_in_start", "keypoints_in_start_slot_mask",
    "native", "native_mask", "state", "state_mask", "motion_target", "motion_mask", "motion_dim_mask", "action",
    "action_mask", "embodiment", "dataset", "episode", "frame", "task", "language",
)


class CloudBuilder:
    """Make the point clouds and keypoints of a collated batch on its device.

    Args:
        embodiments: the embodiment vocabulary, registry entries in id order (the batch's `embodiment` ids).
        faces: {dataset id: (F, 3) int64 faces} of every human source (one topology per source).
        num_points: N.
        bank_oversample: k; robot banks hold k x N points (eq. 17) and every frame draws N of them (App. A-b:
            "resample the resulting set"), as human clouds are drawn from their mesh every frame; 1 makes a robot
            cloud the whole bank every frame (deterministic, no draws). See ``geometry.end_effector``'s docstring.
        robot_draw: how a robot frame draws its N of the bank (``EndEffector.point_cloud``'s ``draw``):
            ``"uniform"`` (the default: the published zoo entries' random stream) or ``"stratified"`` (7x faster;
            the same inclusion probability per bank point).
        point_scale: clouds and keypoints are metres x this (docs/design.md §3: 10).
        pair_frame: "own" | "start".
        augment: a PairAugment for training batches, or None.
        convention: (3, 3) axis convention after eq. 16 / the robot root rotation (default AXIS_CONVENTION).
        seed: seeds the per-device generator of the training draws (robot bank resampling, human mesh sampling,
            augmentation); evaluation batches (``train=False``) draw from a generator re-seeded by their pair ids:
            deterministic. The training generator's state is what `GalaDataModule.state_dict` saves for exact resume.
        keypoints_in_start: build ``keypoints_in_start`` (+ slot mask), with the batched arm FK it needs (module
            docstring). The DataModule passes False unless the model reads them (``keypoint_frame="start"``).
    """

    def __init__(self, embodiments: Sequence, faces: Mapping[int, torch.Tensor], *, num_points: int,
                 bank_oversample: int = BANK_OVERSAMPLE, robot_draw: str = "uniform", point_scale: float = 10.0,
                 pair_frame: str = "own",
                 augment: PairAugment | None = None, convention: torch.Tensor | None = None, seed: int = 0,
                 keypoints_in_start: bool = True) -> None:
        if pair_frame not in PAIR_FRAMES:
            raise ValueError(f"pair_frame must be one of {PAIR_FRAMES}, got {pair_frame!r}")
        if augment is not None and not isinstance(augment, PairAugment):
            raise TypeError(f"augment must be a PairAugment or None, got {type(augment).__name__}")
        self.embodiments = list(embodiments)
        self.faces = {int(k): torch.as_tensor(v, dtype=torch.long) for k, v in faces.items()}
        self._num_vertices = {k: int(v.max()) + 1 for k, v in self.faces.items()}
        self.num_points = int(num_points)
        if isinstance(bank_oversample, bool) or int(bank_oversample) != bank_oversample or bank_oversample < 1:
            raise ValueError(f"bank_oversample must be a positive int, got {bank_oversample!r}")
        self.bank_oversample = int(bank_oversample)
        if robot_draw not in DRAWS:
            raise ValueError(f"robot_draw must be one of {DRAWS}, got {robot_draw!r}")
        self.robot_draw = robot_draw
        self.point_scale = float(point_scale)
        self.pair_frame = pair_frame
        self.augment = augment
        self.convention = (AXIS_CONVENTION if convention is None else torch.as_tensor(convention)).float()
        self.seed = int(seed)
        self.keypoints_in_start = bool(keypoints_in_start)
        self._generators: dict[tuple, torch.Generator] = {}
        self._keypoints: dict[tuple, RobotKeypoints] = {}
        self._end_effectors: dict[tuple, Any] = {}
        self._faces_on: dict[tuple, torch.Tensor] = {}

    # ------------------------------------------------------------------------------------------------ caches
    def generator(self, device: torch.device, kind: str = "train") -> torch.Generator:
        """The builder's `kind` ("train" | "eval") generator on `device` (created once, seeded with `seed`)."""
        device = torch.device(device)
        if device.type == "cuda" and device.index is None:
            device = torch.device("cuda", torch.cuda.current_device())
        key = (device, kind)
        if key not in self._generators:
            self._generators[key] = torch.Generator(device=device).manual_seed(self.seed)
        return self._generators[key]

    def _eval_generator(self, batch: dict[str, Any], device: torch.device) -> torch.Generator:
        """Re-seeded from the batch's pair ids, so an evaluation batch gets the same clouds every time it is seen
        (validation metrics do not wobble with the point sampling between epochs)."""
        ids = (batch["dataset"].cpu().long() * 1_000_003 + batch["episode"].cpu().long()) * 100_003 \
            + batch["frame"].cpu().long()
        digest = int(np.random.SeedSequence([self.seed, *ids.tolist()]).generate_state(1)[0])
        return self.generator(device, "eval").manual_seed(digest)

    def _end_effector(self, emb, side: str, device: torch.device):
        """The ``side`` end effector of ``emb`` on ``device`` with N points per cloud and a bank of k N points."""
        key = (emb.name, side, device)
        if key not in self._end_effectors:
            self._end_effectors[key] = emb.end_effector(side, device).with_bank(
                self.num_points, self.bank_oversample * self.num_points)
        return self._end_effectors[key]

    def _robot_keypoints(self, emb, side: str, device: torch.device) -> RobotKeypoints:
        key = (emb.name, side, device)
        if key not in self._keypoints:
            ee = self._end_effector(emb, side, device)  # the clouds' own: _robots hands its link transforms over
            self._keypoints[key] = RobotKeypoints(ee, emb.keypoint_spec(side, ee.link_names))
        return self._keypoints[key]

    def _faces(self, dataset: int, device: torch.device) -> torch.Tensor:
        key = (dataset, device)
        if key not in self._faces_on:
            if dataset not in self.faces:
                raise KeyError(f"no hand-mesh topology registered for dataset id {dataset}; human sources: "
                               f"{sorted(self.faces)}")
            self._faces_on[key] = self.faces[dataset].to(device)
        return self._faces_on[key]

    # ------------------------------------------------------------------------------------------------ the hook
    @torch.no_grad()
    def __call__(self, batch: dict[str, Any], *, train: bool) -> dict[str, Any]:
        """Collated batch (any device) -> the contract (module docstring); `train` enables the augmentation."""
        missing = [k for k in INTERMEDIATE_KEYS if k not in batch]
        if missing:
            raise KeyError(f"CloudBuilder: the batch lacks {missing}; it must come from gala_exp.data.collate")
        device = batch["joints"].device
        gen = self.generator(device) if train else self._eval_generator(batch, device)
        B = batch["joints"].shape[0]
        N, K = self.num_points, NUM_KEYPOINT_SLOTS
        points = torch.zeros(B, 2, 2, N, 3, device=device)
        points_mask = torch.zeros(B, 2, 2, dtype=torch.bool, device=device)
        keypoints = torch.zeros(B, 2, 2, K, 3, device=device)
        slot_mask = torch.zeros(B, 2, 2, K, dtype=torch.bool, device=device)
        motion = None
        emb_ids = batch["embodiment"].to(device)
        if self.keypoints_in_start:
            kp_start = torch.zeros(B, 2, 2, K, 3, device=device)  # keypoints_in_start (module docstring)
            start_mask = torch.zeros(B, 2, 2, K, dtype=torch.bool, device=device)
            motion = (kp_start, start_mask)
            batch = self._with_arm_wrist_poses(batch, emb_ids, device)
        for e in torch.unique(emb_ids).tolist():
            emb = self.embodiments[e]
            idx = torch.nonzero(emb_ids == e).squeeze(1)
            if emb.kind == "human":
                self._humans(batch, idx, device, gen, points, points_mask, keypoints, slot_mask, motion)
            else:
                self._robots(emb, batch, idx, device, gen, points, points_mask, keypoints, slot_mask, motion)

        points = points * self.point_scale
        keypoints = keypoints * self.point_scale
        if motion is not None:
            kp_start = kp_start * self.point_scale
        if train and self.augment is not None:
            R, s, t = self.augment.sample(B, 2, device=device, dtype=points.dtype, generator=gen)
            points = PairAugment.apply(points, R, s, t)
            keypoints = PairAugment.apply(keypoints, R, s, t)
            if motion is not None:
                kp_start = PairAugment.apply(kp_start, R, s, t)
        slot_mask = slot_mask & points_mask[..., None]
        points = torch.where(points_mask[..., None, None], points, torch.zeros_like(points))
        keypoints = torch.where(slot_mask[..., None], keypoints, torch.zeros_like(keypoints))

        out = {k: v for k, v in batch.items() if k not in INTERMEDIATE_KEYS + OPTIONAL_INTERMEDIATE_KEYS}
        out.update(points=points, points_mask=points_mask, keypoints=keypoints,
                   keypoints_mask=points_mask.clone(), keypoints_slot_mask=slot_mask)
        if motion is not None:
            start_mask = start_mask & points_mask[..., None]
            kp_start = torch.where(start_mask[..., None], kp_start, torch.zeros_like(kp_start))
            out.update(keypoints_in_start=kp_start, keypoints_in_start_slot_mask=start_mask)
        return {k: out[k] for k in CONTRACT_KEYS if motion is not None or k not in IN_START_KEYS}

    # ------------------------------------------------------------------------------------------------ arm FK
    def _with_arm_wrist_poses(self, batch: dict[str, Any], emb_ids: torch.Tensor, device) -> dict[str, Any]:
        """The batch with ``wrist_pose``/``wrist_pose_mask`` filled by the FK of its ``arm_joints`` where a frame has
        arm joints and no recorded pose: one chain call per embodiment and side over all of its rows and both
        frames (float64, rounded to the collated poses' float32). Unchanged where the batch ships no arm joints."""
        if "arm_joints" not in batch:
            return batch
        wmask = batch["wrist_pose_mask"].to(device)
        fill = batch["arm_joints_mask"].to(device) & ~wmask  # (B, 2, 2); a recorded pose wins
        if not bool(fill.any()):
            return batch
        wrist = batch["wrist_pose"].to(device).clone()
        wmask = wmask.clone()
        arm = batch["arm_joints"].to(device)
        has = fill.flatten(1).any(1)
        for e in torch.unique(emb_ids[has]).tolist():
            emb = self.embodiments[e]
            rows = torch.nonzero((emb_ids == e) & has).squeeze(1)
            for side in emb.sides:
                h = SIDES.index(side)
                sel = fill[rows][:, :, h]  # (n, 2)
                if not bool(sel.any()):
                    continue
                chain = emb.arm_chain(side)
                q = arm[rows][:, :, h, : chain.num_joints].reshape(-1, chain.num_joints)
                T = chain(q).reshape(rows.shape[0], 2, 4, 4).to(wrist.dtype)
                wrist[rows, :, h] = torch.where(sel[..., None, None], T, wrist[rows, :, h])
                wmask[rows, :, h] = wmask[rows, :, h] | sel
        return {**batch, "wrist_pose": wrist, "wrist_pose_mask": wmask}

    # ------------------------------------------------------------------------------------------------ humans
    def _humans(self, batch, idx, device, gen, points, points_mask, keypoints, slot_mask, motion) -> None:
        from gala_exp.embodiments.human import point_cloud_from_mesh

        C = self.convention.to(device)
        ds_ids = batch["dataset"].to(device)[idx]
        for d in torch.unique(ds_ids).tolist():
            sub = idx[ds_ids == d]
            faces = self._faces(d, device)
            nv = self._num_vertices[d]
            verts = batch["hand_vertices"][sub][..., :nv, :]  # (n, 2, 2, nv, 3)
            kp = batch["hand_keypoints"][sub]  # (n, 2, 2, 21, 3)
            valid = batch["hand_valid"][sub]  # (n, 2, 2)
            if self.pair_frame == "start":
                ref, ref_valid = kp[:, :1].expand_as(kp), valid[:, :1].expand_as(valid)
            else:
                ref, ref_valid = kp, valid
            n = sub.shape[0]
            cloud, ok = point_cloud_from_mesh(verts.reshape(n * 4, nv, 3), faces, ref.reshape(n * 4, 21, 3),
                                              self.num_points, gen, convention=C)
            good = valid & ref_valid & ok.reshape(n, 2, 2)
            points[sub] = cloud.reshape(n, 2, 2, self.num_points, 3)
            points_mask[sub] = good
            local = canonicalize(kp, ref, C)  # (n, 2, 2, 21, 3); zeros where the reference frame is degenerate
            keypoints[sub] = local[..., list(HUMAN_KEYPOINT_INDICES), :]
            slot_mask[sub] = good[..., None].expand(-1, -1, -1, NUM_KEYPOINT_SLOTS)
            if motion is None:
                continue
            # keypoints_in_start: the goal in the start's palm frame where the start's frame is known
            slots = list(HUMAN_KEYPOINT_INDICES)
            own, own_ok = canonicalize(kp, kp, C, return_valid=True)
            in_start, start_ok = canonicalize(kp, kp[:, :1].expand_as(kp), C, return_valid=True)
            known = valid[:, 0] & start_ok[:, 0] & start_ok[:, 1]  # (n, 2): start palm frame well defined
            goal = torch.where(known[..., None, None], in_start[:, 1], own[:, 1])
            motion[0][sub] = torch.stack([own[:, 0], goal], dim=1)[..., slots, :]
            frame_ok = valid & own_ok  # (n, 2, 2) the frame's own keypoints are usable
            m = frame_ok[..., None].expand(-1, -1, -1, NUM_KEYPOINT_SLOTS).clone()
            m[:, 1, :, 0] &= known  # the goal's wrist slot needs the start's frame
            motion[1][sub] = m

    # ------------------------------------------------------------------------------------------------ robots
    def _robots(self, emb, batch, idx, device, gen, points, points_mask, keypoints, slot_mask, motion) -> None:
        n = idx.shape[0]
        joints = batch["joints"][idx]  # (n, 2, 2, J)
        jmask = batch["joints_mask"][idx]  # (n, 2, 2)
        C = self.convention.to(device)
        for side in emb.sides:
            h = SIDES.index(side)
            ee = self._end_effector(emb, side, device)
            kpf = self._robot_keypoints(emb, side, device)
            q = joints[:, :, h, : ee.num_joints].reshape(n * 2, ee.num_joints).to(ee.dtype)
            T = ee.link_transforms(q)  # one FK for the cloud and the keypoints
            pts = ee.point_cloud(q, gen, transforms=T, draw=self.robot_draw)  # (2n, N, 3): each frame its own subset
            kp = kpf(q, T)  # (2n, K, 3) root frame
            pts, kp = pts.reshape(n, 2, -1, 3), kp.reshape(n, 2, NUM_KEYPOINT_SLOTS, 3)
            valid = jmask[:, :, h]
            R = (C @ emb.canonical_rotation[side].to(device)).to(pts.dtype)
            if motion is not None or self.pair_frame == "start":
                pose = batch["wrist_pose"][idx][:, :, h].to(device=device, dtype=pts.dtype)  # (n, 2, 4, 4)
                pmask = batch["wrist_pose_mask"][idx][:, :, h].to(device)
                eye = torch.eye(4, dtype=pose.dtype, device=device)
                pose = torch.where(pmask[..., None, None], pose, eye)  # unknown poses: identity, never solved on
                rel = torch.linalg.solve(pose[:, 0], pose[:, 1])  # T_t^-1 T_g: goal root -> start root
            if motion is not None:
                known = pmask[:, 0] & pmask[:, 1]  # (n,)
                kp_goal = torch.where(known[:, None, None], _transform(rel, kp[:, 1]), kp[:, 1])
                motion[0][idx, :, h] = (torch.stack([kp[:, 0], kp_goal], dim=1) @ R.T).float()
                m = kpf.slot_mask.to(device)[None, None] & valid[..., None]  # (n, 2, K)
                m[:, 1, 0] &= known  # the goal's wrist slot needs both wrist poses
                motion[1][idx, :, h] = m
            if self.pair_frame == "start":
                pts = torch.cat([pts[:, :1], _transform(rel, pts[:, 1])[:, None]], dim=1)
                kp = torch.cat([kp[:, :1], _transform(rel, kp[:, 1])[:, None]], dim=1)
                valid = valid & pmask[:, :1] & pmask
            points[idx, :, h] = (pts @ R.T).float()
            keypoints[idx, :, h] = (kp @ R.T).float()
            points_mask[idx, :, h] = valid
            slot_mask[idx, :, h] = kpf.slot_mask.to(device)[None, None] & valid[..., None]


def _transform(T: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Apply homogeneous transforms T (n, 4, 4) to points x (n, M, 3)."""
    return x @ T[:, :3, :3].transpose(-1, -2) + T[:, None, :3, 3]
