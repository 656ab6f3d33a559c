"""`GalaDataModule`: the one LightningDataModule for stage 1, the motion probe and stage 2 (docs/design.md §3, §4).

::

    sources (LeRobot roots) ──setup()──> PairSource per source: validated metadata, EpisodeTable
        └─ episode-level splits (stage1/stage2: split_episodes, 1% val, seed 42; probe: probe_split, App. B)
           └─ PairIndex per (split, source): (episode, t, t+k), k = round(goal_offset_s * fps)
    train: BalancedPairSampler (source weights x task x episode, DDP-sharded, set_epoch each epoch)
    val/test: SequentialPairSampler (every pair once, contiguous block per rank)
        └─ workers: PairSource.sample -> uint8 frames, state/action rows, joint vectors, hand meshes -> collate
           └─ on_after_batch_transfer (model's device): CloudBuilder -> points, keypoints, masks (and, for
              keypoint_frame="start", the arm FK and keypoints_in_start); PairAugment on
              training batches only -> the docs/design.md §3 batch contract (`gala_exp.batch.Batch`: every key and
              shape)

`stage` picks the splits and what is required: "stage1" (train/val), "probe" (train/val/test in App. B's
proportions), "stage2" (train/val; every source has actions, or says ``actions: false`` and trains the bridge alone).
The same batch contract comes out of all three.

Nothing is read at construction, so data configs compose and instantiate anywhere; `setup()` opens the sources and
raises the clear errors (missing roots, Hub ids, unknown embodiments, absent cameras/features).

DDP: the samplers shard by rank themselves (taken from the trainer, else torch.distributed). They are wrapped in
`RankShardedSampler`, a `DistributedSampler` subclass, so that Lightning's `use_distributed_sampler` (on by default)
leaves them alone instead of sharding them a second time; Lightning calls `set_epoch` on them at every epoch start
(`fit_loop` -> `_set_sampler_epoch`), and `train_dataloader()` also sets the trainer's current epoch when it is
(re)built, so a resumed run continues the right draw. Training shards have equal lengths (the sampler pads the
epoch); validation shards hold every pair exactly once and so may differ by one sample: reduce validation metrics
per epoch (Lightning's default for `validation_step` logging), not with per-step `sync_dist`.

Resume (`ckpt_path=...`) is exact, also from the middle of an epoch: `state_dict()` (Lightning stores it in the
checkpoint) records the training epoch, how many training batches of it went through `on_after_batch_transfer` (the
ones the model consumed: Lightning prefetches the next raw batch, but transfers it only when it runs it) and the
state of the on-device training generator (robot bank resampling, human mesh sampling, augmentation).
`load_state_dict` makes the resumed epoch's sampler skip the consumed batches and puts the generator back, so steps
after a resume see the same samples and the same draws as an uninterrupted run. Lightning's own answer for a
mid-epoch restart is to start the epoch's iteration again from its first batch (with a warning), which repeats the
first batches and changes every later step. Under DDP Lightning saves rank 0's state only: every rank's sampler position
is restored (the batch counts are equal), the generator of rank 0 only (the others restart theirs from their seeds, with
a warning).

Models must not override `on_after_batch_transfer` themselves: Lightning then uses the DataModule's (with a warning),
which is the one that makes the point clouds.
"""

from __future__ import annotations

import itertools
import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytorch_lightning as pl
import torch
from torch.utils.data import DataLoader, Dataset, DistributedSampler, Sampler

from gala_exp import embodiments
from gala_exp.batch import Batch, SampleBatch
from gala_exp.data.clouds import PAIR_FRAMES, CloudBuilder

#: ``keypoint_frame`` values: the hand-motion variant's ``keypoint_frame`` (`HandMotionGeometry.KEYPOINT_FRAMES`)
KEYPOINT_FRAMES = ("own", "start")
from gala_exp.data.collate import collate
from gala_exp.data.mixture import WEIGHTINGS, Mixture
from gala_exp.data.pairs import PairIndex
from gala_exp.data.sampler import BALANCE_MODES, BalancedPairSampler, SequentialPairSampler, decode_global_ids
from gala_exp.data.sources import BatchLayout, PairSource, SourceConfig
from gala_exp.data.splits import PROBE_SPLIT_SAMPLES, probe_split, split_episodes
from gala_exp.embodiments.keypoints import NUM_KEYPOINT_SLOTS
from gala_exp.geometry.augment import PairAugment
from gala_exp.geometry.end_effector import BANK_OVERSAMPLE, DRAWS

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_EMBODIMENTS", "STAGES", "GalaDataModule", "PairDataset", "RankShardedSampler"]

STAGES = ("stage1", "probe", "stage2")
#: The embodiment vocabulary: position = the batch's `embodiment` id. The registry's (`embodiments.vocabulary()`, which
#: the data configs read as `${gala:embodiments}`), so ids mean the same thing whatever the mixture.
DEFAULT_EMBODIMENTS: tuple[str, ...] = embodiments.vocabulary()


class PairDataset(Dataset):
    """Global pair id (ConcatDataset order over the sources, see `sampler`) -> one sample dict.

    Args:
        sources: the opened sources, in dataset-id order.
        indices: one PairIndex per source (this split's pairs).
        layout: the padded widths.
    """

    def __init__(self, sources: Sequence[PairSource], indices: Sequence[PairIndex], layout: BatchLayout) -> None:
        if len(sources) != len(indices):
            raise ValueError(f"PairDataset: {len(sources)} sources but {len(indices)} pair indices")
        self.sources = list(sources)
        self.indices = list(indices)
        self.layout = layout
        self.offsets = np.concatenate([[0], np.cumsum([len(i) for i in indices])]).astype(np.int64)

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, i: int) -> tuple[int, int, int, int]:
        """Global id -> (source index, episode id, t, t+k)."""
        src, pair = decode_global_ids(self.offsets, [int(i)])
        ep, t, g = self.indices[int(src[0])].decode(pair)
        return int(src[0]), int(ep[0]), int(t[0]), int(g[0])

    def __getitem__(self, i: int) -> dict[str, Any]:
        s, ep, t, g = self.locate(i)
        return self.sources[s].sample(ep, t, g, self.layout)


class RankShardedSampler(DistributedSampler):
    """Marks a sampler that already shards by rank as distributed, so Lightning does not wrap it again.

    Lightning replaces the sampler of every DataLoader that is not a `DistributedSampler` when it runs distributed
    with `use_distributed_sampler=True` (its default); our samplers shard themselves and must keep their order.
    Only the type is borrowed: `DistributedSampler.__init__` is not called (it wants a dataset and a process group).
    """

    def __init__(self, sampler: BalancedPairSampler | SequentialPairSampler) -> None:  # noqa: D107
        Sampler.__init__(self)
        self.sampler = sampler
        self.num_replicas, self.rank = sampler.num_replicas, sampler.rank
        self.epoch = 0
        self.shuffle = isinstance(sampler, BalancedPairSampler)
        self.drop_last = False
        self.resume_epoch, self.resume_skip = -1, 0

    def resume_at(self, epoch: int, skip: int) -> None:
        """Iterating epoch ``epoch`` skips its first ``skip`` ids (consumed before a checkpoint); other epochs are
        whole. ``__len__`` stays the whole epoch's: Lightning counts the consumed batches itself."""
        self.resume_epoch, self.resume_skip = int(epoch), int(skip)

    def __iter__(self):
        if self.resume_skip and self.sampler_epoch() == self.resume_epoch:
            return itertools.islice(iter(self.sampler), self.resume_skip, None)
        return iter(self.sampler)

    def sampler_epoch(self) -> int:
        return int(getattr(self.sampler, "epoch", self.epoch))

    def __len__(self) -> int:
        return len(self.sampler)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)
        self.sampler.set_epoch(int(epoch))


def _worker_init(_: int) -> None:
    torch.set_num_threads(1)  # decoding and resizing per sample; many workers x many threads oversubscribe


def _int(value, name: str, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
        raise ValueError(f"GalaDataModule: {name} must be an integer >= {lo}, got {value!r}")
    return int(value)


class GalaDataModule(pl.LightningDataModule):
    """Stage 1 / probe / stage 2 data over a mixture of LeRobot sources (module docstring).

    Args:
        sources: the sources, a mapping name -> source keys or a list of mappings with "name" (keys:
            `sources.SourceConfig`: embodiment, root, cameras {video key: view slot}, weight, frames, version,
            state_key, action_key, fps, hands, state_groups, action_groups, privileged_key, actions,
            motion_truth); in the mapping, a source set to null is left out (``data.sources.<name>=null`` drops
            one of a config's sources).
        stage: "stage1" | "probe" | "stage2".
        weighting: "frames" (Table VIII shares; sources without `frames` use their own frame count), "uniform" or
            "explicit" (`weight`).
        embodiments: the embodiment vocabulary (ids = positions); every source's embodiment must be in it.
        num_embodiments: len(embodiments), exposed for model configs; checked when given.
        image_size: (H, W) every camera is resized to.
        num_views: V view slots.
        num_points: N points per hand cloud (1024 in App. A).
        bank_oversample: robot banks hold bank_oversample x N points and each frame resamples N of them (App. A-b,
            eq. 17-19: "resample the resulting set"; `clouds.CloudBuilder`); 1 = deterministic robot clouds.
        robot_draw: "uniform" | "stratified", how each robot frame draws its N (`clouds.CloudBuilder`).
        native_dim, state_dim, action_dim: padded widths of `native`, `state`, `action`.
        action_horizon: steps of the `action` chunk (16, docs/design.md §10).
        batch_size: per device.
        num_workers, pin_memory (None: when CUDA is available), persistent_workers, prefetch_factor: DataLoader.
        seed: the training sampler and the on-device draws (resampling, mesh sampling, augmentation).
        split_seed: the episode splits (42, App. E-b); kept apart from `seed` so that runs with seeds 42/43/44
            (App. B) share one split.
        goal_offset_s: goal frame offset (0.8 s; `pairs`).
        stride, eval_stride: start-frame stride of the training / validation+test pair indices.
        val_fraction, min_val_episodes: `split_episodes` (stage 1/2).
        denoised_fraction: stage 1/2: a further seeded share of each source's episodes as a "denoised" split
            (App. E-b: 0.1%), the second validation loader; 0: none (validation is the one loader).
        eval_samples: the samples one evaluation draws from each evaluation split, in total over the ranks (App.
            E-b: 10 batches of 32 = 320); None: every pair.
        probe_fractions: `probe_split` train/val/test sizes (App. B's 43,580 / 7,008 / 6,884).
        point_scale: clouds in metres x this (10).
        pair_frame: "own" | "start" (docs/design.md §3; `clouds`).
        keypoint_frame: the keypoint frame the model reads, "own" | "start" (the data configs set it from
            ``model.geometry.keypoint_frame``, "own" where the model has none): "start" also builds
            ``keypoints_in_start`` and runs the arm FK it needs, batched on the device (`clouds`); "own" builds
            neither (GALA and the other variants read only ``keypoints`` or nothing of it), and the batch lacks
            the two keys.
        augment: PairAugment for training batches; None disables.
        axis_convention: (3, 3) fixed axis convention after eq. 16 (None: identity, `hand.AXIS_CONVENTION`).
        samples_per_epoch: training draws per epoch over all ranks (None: the training pair count).
        balance: "task" | "episode" | "pair" (`BalancedPairSampler`).
        drop_last: drop the last incomplete training batch.
        build_if_missing: build the embedded mini corpus (`data.mini.corpus.ensure_corpus`) under the common parent
            of the source roots when some are missing.
        mini_scale, mini_seed: the mini corpus size ("default" | "tiny") and seed that `build_if_missing` makes.
        frame_cache: decode and resize every camera frame once, at `setup()`, into a uint8 memmap per (source,
            camera) under `frame_cache_dir`, and read pairs from it (`data.frame_cache`: the same values as
            decoding; a small-corpus option — every frame at the training size — on in `data=mini`).
        frame_cache_dir: where the caches live (required when `frame_cache` is on).
        stage2: `stage="stage2"` only: ``video`` (GR1VideoTransform's keyword arguments), ``video_by_embodiment``
            ({embodiment name: keyword arguments over ``video``'s} for embodiments framed otherwise — a full-frame
            camera has no letterbox to crop) and ``stage1_input``
            (``image_size`` [H, W] and ``num_views`` of the frozen stage-1 tokenizer's data contract: the pair's
            images are resized and their view slots padded to it). Batches are then the VLA's inputs
            (`data.stage2.Stage2Batcher`) with the stage-1 contract of the same samples under ``"stage1"``, from
            which the tokenizer computes the bridge targets; the action normaliser is fitted on the training
            split at `setup()` (or restored with `load_stage2_metadata`, e.g. from a checkpoint).
        privileged_key: a numeric feature (``observation.environment_state``) every source without its own
            ``privileged_key`` appends to its state, as the state key ``environment`` (the privileged control).
    """

    def __init__(
        self,
        sources: Mapping[str, Mapping] | Sequence[Mapping],
        *,
        stage: str = "stage1",
        weighting: str = "frames",
        embodiments: Sequence[str] = DEFAULT_EMBODIMENTS,
        num_embodiments: int | None = None,
        image_size: Sequence[int] = (96, 96),
        num_views: int = 1,
        num_points: int = 1024,
        bank_oversample: int = BANK_OVERSAMPLE,
        robot_draw: str = "uniform",
        native_dim: int = 12,
        num_keypoints: int = NUM_KEYPOINT_SLOTS,
        state_dim: int = 44,
        action_dim: int = 44,
        action_horizon: int = 16,
        batch_size: int = 16,
        num_workers: int = 2,
        pin_memory: bool | None = None,
        persistent_workers: bool = True,
        prefetch_factor: int = 2,
        seed: int = 42,
        split_seed: int = 42,
        goal_offset_s: float = 0.8,
        stride: int = 1,
        eval_stride: int = 1,
        val_fraction: float = 0.01,
        min_val_episodes: int = 1,
        denoised_fraction: float = 0.0,
        eval_samples: int | None = None,
        probe_fractions: Sequence[float] = PROBE_SPLIT_SAMPLES,
        point_scale: float = 10.0,
        pair_frame: str = "own",
        keypoint_frame: str = "own",
        augment: PairAugment | None = None,
        axis_convention: Sequence[Sequence[float]] | None = None,
        samples_per_epoch: int | None = None,
        balance: str = "task",
        drop_last: bool = True,
        build_if_missing: bool = False,
        mini_scale: str = "default",
        mini_seed: int = 0,
        frame_cache: bool = False,
        frame_cache_dir: str | None = None,
        stage2: Mapping[str, Any] | None = None,
        privileged_key: str | None = None,
    ) -> None:
        super().__init__()
        if num_keypoints != NUM_KEYPOINT_SLOTS:
            raise ValueError(f"GalaDataModule: num_keypoints is fixed by the contract's keypoint slots "
                             f"({NUM_KEYPOINT_SLOTS}: wrist, 5 MCP-level joints, 5 fingertips), got {num_keypoints}")
        self.num_keypoints = NUM_KEYPOINT_SLOTS
        self.mini_scale, self.mini_seed = str(mini_scale), int(mini_seed)
        if stage not in STAGES:
            raise ValueError(f"GalaDataModule: stage must be one of {STAGES}, got {stage!r}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"GalaDataModule: weighting must be one of {WEIGHTINGS}, got {weighting!r}")
        if balance not in BALANCE_MODES:
            raise ValueError(f"GalaDataModule: balance must be one of {BALANCE_MODES}, got {balance!r}")
        if pair_frame not in PAIR_FRAMES:
            raise ValueError(f"GalaDataModule: pair_frame must be one of {PAIR_FRAMES}, got {pair_frame!r}")
        if augment is not None and not isinstance(augment, PairAugment):
            raise TypeError(f"GalaDataModule: augment must be a PairAugment or None, got {type(augment).__name__}")
        self.data_stage = stage
        self.stage2_config = dict(stage2 or {})
        known = {"video", "video_by_embodiment", "stage1_input", "relative_actions", "min_std"}
        unknown = set(self.stage2_config) - known
        if unknown:
            raise ValueError(f"GalaDataModule: unknown stage2 keys {sorted(unknown)} ({', '.join(sorted(known))})")
        self.stage2_batcher = None
        self._stage2_metadata: dict[str, Any] | None = None
        #: stage 2: ``batch -> (B, N) codes | None`` (the model's code cache, set by VLAModule at fit start): a batch
        #: whose pairs all have codes skips the stage-1 view
        self.code_lookup = None
        self.source_configs = self._parse_sources(sources)
        if privileged_key is not None:  # the privileged control: every source's state gains this feature
            self.source_configs = [c if c.privileged_key is not None else replace(c, privileged_key=str(
                privileged_key)) for c in self.source_configs]
        self.embodiment_names = tuple(str(e) for e in embodiments)
        if len(set(self.embodiment_names)) != len(self.embodiment_names):
            raise ValueError(f"GalaDataModule: embodiments has duplicates: {list(self.embodiment_names)}")
        if num_embodiments is not None and int(num_embodiments) != len(self.embodiment_names):
            raise ValueError(f"GalaDataModule: num_embodiments={num_embodiments} but the vocabulary has "
                             f"{len(self.embodiment_names)} names {list(self.embodiment_names)}")
        unknown = [c.name for c in self.source_configs if c.spec.embodiment not in self.embodiment_names]
        if unknown:
            bad = {n: self.source_configs[[c.name for c in self.source_configs].index(n)].spec.embodiment
                   for n in unknown}
            raise KeyError(f"GalaDataModule: sources {bad} use embodiments outside the vocabulary "
                           f"{list(self.embodiment_names)}; add them to data.embodiments")
        size = tuple(int(x) for x in image_size)
        if len(size) != 2 or min(size) < 1:
            raise ValueError(f"GalaDataModule: image_size must be [H, W] of positive ints, got {image_size!r}")
        self.image_size = size
        self.num_views = _int(num_views, "num_views")
        self.num_points = _int(num_points, "num_points")
        self.bank_oversample = _int(bank_oversample, "bank_oversample")
        if robot_draw not in DRAWS:
            raise ValueError(f"robot_draw must be one of {DRAWS}, got {robot_draw!r}")
        self.robot_draw = str(robot_draw)
        self.native_dim = _int(native_dim, "native_dim")
        self.state_dim = _int(state_dim, "state_dim")
        self.action_dim = _int(action_dim, "action_dim")
        self.action_horizon = _int(action_horizon, "action_horizon")
        self.batch_size = _int(batch_size, "batch_size")
        self.num_workers = _int(num_workers, "num_workers", 0)
        self.pin_memory = pin_memory
        self.persistent_workers = bool(persistent_workers)
        self.prefetch_factor = _int(prefetch_factor, "prefetch_factor")
        self.seed = _int(seed, "seed", 0)
        self.split_seed = _int(split_seed, "split_seed", 0)
        self.goal_offset_s = float(goal_offset_s)
        self.stride = _int(stride, "stride")
        self.eval_stride = _int(eval_stride, "eval_stride")
        self.val_fraction = float(val_fraction)
        self.min_val_episodes = _int(min_val_episodes, "min_val_episodes")
        self.denoised_fraction = float(denoised_fraction or 0.0)
        if self.denoised_fraction > 0 and stage != "stage2":
            raise ValueError(f"GalaDataModule: denoised_fraction is stage 2's denoised split (App. E-b); stage "
                             f"{stage!r} has none, got {denoised_fraction!r}")
        self.eval_samples = None if eval_samples is None else _int(eval_samples, "eval_samples")
        self.probe_fractions = tuple(float(f) for f in probe_fractions)
        self.point_scale = float(point_scale)
        if not self.point_scale > 0:
            raise ValueError(f"GalaDataModule: point_scale must be > 0, got {point_scale!r}")
        self.pair_frame = pair_frame
        if keypoint_frame not in KEYPOINT_FRAMES:
            raise ValueError(f"GalaDataModule: keypoint_frame must be one of {KEYPOINT_FRAMES}, got "
                             f"{keypoint_frame!r}")
        self.keypoint_frame = keypoint_frame
        self.augment = augment
        self.axis_convention = None if axis_convention is None else torch.as_tensor(
            [[float(x) for x in row] for row in axis_convention], dtype=torch.float32)
        if self.axis_convention is not None and self.axis_convention.shape != (3, 3):
            raise ValueError(f"GalaDataModule: axis_convention must be 3x3, got {tuple(self.axis_convention.shape)}")
        self.samples_per_epoch = None if samples_per_epoch is None else _int(samples_per_epoch, "samples_per_epoch")
        self.weighting = weighting
        self.balance = balance
        self.drop_last = bool(drop_last)
        self.build_if_missing = bool(build_if_missing)
        self.frame_cache = bool(frame_cache)
        self.frame_cache_dir = None if frame_cache_dir is None else Path(frame_cache_dir)
        if self.frame_cache and self.frame_cache_dir is None:
            raise ValueError("GalaDataModule: frame_cache=true needs frame_cache_dir (where the caches are written)")
        self.sources: list[PairSource] = []
        self.indices: dict[str, list[PairIndex]] = {}
        self.splits: dict[str, dict[str, np.ndarray]] = {}
        self.datasets: dict[str, PairDataset] = {}
        self.weights: np.ndarray | None = None
        self.layout: BatchLayout | None = None
        self.cloud_builder: CloudBuilder | None = None
        # resume bookkeeping (state_dict): training batches transferred in `_train_epoch`, the training device, and
        # what a checkpoint asked to restore before the loader / the generator existed
        self._train_epoch, self._train_batches = 0, 0
        self._train_device: torch.device | None = None
        self._pending_generator: tuple[str, torch.Tensor] | None = None

    # ------------------------------------------------------------------------------------------------ config
    @staticmethod
    def _parse_sources(sources) -> list[SourceConfig]:
        if isinstance(sources, Mapping):
            configs = [SourceConfig.from_config(v, name=str(k)) for k, v in sources.items() if v is not None]
        elif isinstance(sources, Sequence) and not isinstance(sources, (str, bytes)):
            configs = [SourceConfig.from_config(v) for v in sources]
        else:
            raise ValueError(f"GalaDataModule: sources must be a mapping name -> source or a list of sources, got "
                             f"{type(sources).__name__}")
        if not configs:
            raise ValueError("GalaDataModule: no sources (every one is null or none is given)")
        names = [c.name for c in configs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"GalaDataModule: duplicate source names {dup}")
        return configs

    @property
    def num_embodiments(self) -> int:
        return len(self.embodiment_names)

    @property
    def source_names(self) -> tuple[str, ...]:
        """Source names in dataset-id order (the batch's `dataset` ids)."""
        return tuple(c.name for c in self.source_configs)

    @property
    def split_names(self) -> tuple[str, ...]:
        if self.data_stage == "probe":
            return ("train", "val", "test")
        return ("train", "val", "denoised") if self.denoised_fraction > 0 else ("train", "val")

    # ------------------------------------------------------------------------------------------------ setup
    def prepare_data(self) -> None:
        """Build the mini corpus if asked and missing (Lightning runs this on one process per node)."""
        self._build_missing()

    def _build_missing(self) -> None:
        """`ensure_corpus` under the roots' common parent when a root is missing or the parent is a mini corpus
        (its `corpus.json`: then a stale or half-built corpus is completed). Roots elsewhere are never touched."""
        if not self.build_if_missing:
            return
        roots = [Path(c.spec.root) for c in self.source_configs if c.spec.root is not None]
        parents = {r.parent for r in roots}
        missing = [r for r in roots if not r.exists()]
        if len(parents) != 1:
            if missing:
                raise ValueError(f"build_if_missing: the sources lie under several folders {sorted(map(str, parents))}"
                                 f"; the mini corpus is built under one root")
            return
        root = parents.pop()
        if not missing and not (root / "corpus.json").is_file():
            return
        from gala_exp.synth.mini.corpus import ensure_corpus

        if missing:
            log.info("building the mini corpus under %s (first use; a few minutes)", root)
        ensure_corpus(root, seed=self.mini_seed, scale=self.mini_scale, progress=True)

    def _world(self) -> tuple[int, int]:
        trainer = getattr(self, "trainer", None)
        if trainer is not None:
            return int(trainer.world_size), int(trainer.global_rank)
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            return torch.distributed.get_world_size(), torch.distributed.get_rank()
        return 1, 0

    def setup(self, stage: str | None = None) -> None:
        """Open the sources, split their episodes and index the pairs (idempotent; `stage` is Lightning's)."""
        if self.datasets:
            return
        world, rank = self._world()
        if world == 1:
            self._build_missing()  # outside a trainer nobody calls prepare_data
        from gala_exp import embodiments as registry

        sources = []
        for d, cfg in enumerate(self.source_configs):
            sources.append(PairSource(cfg, dataset_id=d,
                                      embodiment_id=self.embodiment_names.index(cfg.spec.embodiment)))
        joint_dim = max([max(s.joint_dims.values()) for s in sources if s.joint_dims] or [1])
        vertex_dim = max([s.num_vertices for s in sources] or [1]) or 1
        arm_dim = max([max(s.arm_dims.values()) for s in sources if s.arm_dims] or [1])
        self.layout = BatchLayout(self.image_size, self.num_views, self.state_dim, self.native_dim,
                                  self.action_dim, self.action_horizon, joint_dim, vertex_dim, arm_dim)
        for s in sources:
            s.check_layout(self.layout, need_action=self.data_stage == "stage2")
            if self.pair_frame == "start" and s.kind != "human" and not s.full_pose:
                raise ValueError(
                    f"pair_frame='start' needs the wrist pose of every robot frame, but source {s.name!r} "
                    f"({s.embodiment.name}, {s.raw_state_dim}-d state) records none; use pair_frame='own' or a "
                    f"full-pose source (inspire, xhand with the 21-d layout)")
        if self.frame_cache:
            self._open_frame_caches(sources, rank)
        self.sources = sources

        self.splits = {s.name: self._split(s) for s in sources}
        for split in self.split_names:
            step = self.stride if split == "train" else self.eval_stride
            self.indices[split] = [PairIndex(s.table, self.goal_offset_s, stride=step,
                                             episodes=self.splits[s.name][split]) for s in sources]
            self.datasets[split] = PairDataset(sources, self.indices[split], self.layout)
        self._check_leaks()

        specs = [c.spec for c in self.source_configs]
        if self.weighting == "frames":  # sources without a configured frame count weigh by their own
            specs = [replace(sp, frames=s.reader.num_frames) if sp.frames is None else sp
                     for sp, s in zip(specs, sources)]
        self.weights = np.array(Mixture(specs, weighting=self.weighting).weights, dtype=np.float64)

        faces = {s.dataset_id: torch.as_tensor(s.hands.faces) for s in sources if s.hands is not None}
        embs = [registry.get(n) if n in {s.embodiment.name for s in sources} else None
                for n in self.embodiment_names]
        augment = self.augment
        if self.data_stage == "stage2" and augment is not None:  # App. E-b: no stage-1 augmentation in stage 2
            log.info("stage 2: the frozen tokenizer's clouds are not augmented (App. E-b); data.augment is ignored")
            augment = None
        self.cloud_builder = CloudBuilder(embs, faces, num_points=self.num_points,
                                          bank_oversample=self.bank_oversample, robot_draw=self.robot_draw,
                                          point_scale=self.point_scale,
                                          pair_frame=self.pair_frame, augment=augment,
                                          keypoints_in_start=self.keypoint_frame == "start",
                                          convention=self.axis_convention,
                                          seed=int(np.random.SeedSequence([self.seed, rank]).generate_state(1)[0]))
        for split in self.split_names:
            n = [len(i) for i in self.indices[split]]
            log.info("%s %s: %d pairs (%s)", self.data_stage, split, sum(n),
                     ", ".join(f"{s.name}={k}" for s, k in zip(sources, n)))

    def _open_frame_caches(self, sources: Sequence[PairSource], rank: int) -> None:
        """Attach each source's frame cache, building it first where absent or stale (`data.frame_cache`)."""
        from gala_exp.data.frame_cache import FrameCache

        for s in sources:
            s.frame_cache = FrameCache.open(self.frame_cache_dir, s.name, s.reader, list(s.cameras), self.image_size,
                                            progress=rank == 0)

    def _split(self, source: PairSource) -> dict[str, np.ndarray]:
        if self.data_stage == "probe":
            return probe_split(source.table, self.probe_fractions, self.split_seed, goal_offset_s=self.goal_offset_s,
                               stride=self.stride)
        out = split_episodes(source.table, self.val_fraction, self.split_seed, self.min_val_episodes,
                             denoised_fraction=self.denoised_fraction)
        return {k: out[k] for k in self.split_names}

    def _check_leaks(self) -> None:
        """No episode in two splits (the splitters guarantee it; this guards against future edits)."""
        for name, parts in self.splits.items():
            seen: dict[int, str] = {}
            for split, ids in parts.items():
                for e in ids.tolist():
                    if e in seen:
                        raise RuntimeError(f"source {name!r}: episode {e} is in both {seen[e]!r} and {split!r}")
                    seen[e] = split

    def stage2_keys(self) -> tuple[list[tuple[str, int]], list[tuple[str, int]]]:
        """(state keys, action keys): the (group, width) pairs every source with actions shares (stage 2 encodes
        the state and normalises the actions per key); a clear error where sources disagree or have no groups."""
        self._require_setup("train")
        seen = None
        for s in self.sources:
            if s.action_key is None:
                continue
            keys = (s.group_keys("state"), s.group_keys("action"))
            if keys[0] is None or keys[1] is None:
                raise ValueError(f"stage 2: source {s.name!r} needs state_groups and action_groups (the per-key "
                                 "state encoding and action normalisation read them)")
            if seen is not None and keys != seen[1]:
                raise ValueError(f"stage 2: sources {seen[0]!r} and {s.name!r} have different state/action groups "
                                 f"({seen[1]} vs {keys})")
            seen = (s.name, keys)
        if seen is None:
            raise ValueError(f"stage 2: no source of {list(self.source_names)} has actions")
        return seen[1]

    def action_statistics(self, split: str = "train", *, relative: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Every frame's action vector of ``split``'s episodes (sources with actions), in the layout's
        ``action_dim`` columns (each source's ``action_groups`` order): (N, action_dim) float64 and its validity
        mask (finite, inside the source's width). What stage 2's per-key normalisation is fitted on.

        ``relative``: instead, every (frame t, chunk step i) offset ``action[t + i] - state[t]`` (the state's first
        columns are the action keys' joints), steps past an episode's end left out, as the batches mask them."""
        self._require_setup(split)
        rows, masks = [], []
        steps = range(self.action_horizon) if relative else range(1)
        for s in self.sources:
            if s.action_key is None:
                continue
            for e in self.splits[s.name][split].tolist():
                n = s.reader.episode(e).length
                keys = [s.action_key, s.state_key] if relative else [s.action_key]
                frames = s.reader.get_frames(e, np.arange(n), keys)
                a = np.asarray(frames[s.action_key], dtype=np.float64).reshape(n, -1)[:, s.action_index]
                d = a.shape[1]
                if relative:
                    st = np.asarray(frames[s.state_key], dtype=np.float64).reshape(n, -1)[:, s.state_index]
                    if st.shape[1] < d:
                        raise ValueError(f"relative actions: source {s.name!r} has {st.shape[1]} state values "
                                         f"for {d} action values")
                for i in steps:
                    t = np.arange(n - i)
                    v = a[t + i] - st[t, :d] if relative else a
                    out = np.zeros((len(t), self.action_dim))
                    m = np.zeros((len(t), self.action_dim), dtype=bool)
                    out[:, :d] = np.where(np.isfinite(v), v, 0.0)
                    m[:, :d] = np.isfinite(v)
                    rows.append(out)
                    masks.append(m)
        if not rows:
            raise ValueError(f"action_statistics: no source of {list(self.source_names)} has actions in {split!r}")
        return np.concatenate(rows), np.concatenate(masks)

    # ------------------------------------------------------------------------------------------------ loaders
    def _require_setup(self, split: str) -> None:
        if not self.datasets:
            self.setup()
        if split not in self.datasets:
            raise ValueError(f"stage {self.data_stage!r} has no {split!r} split; splits: {list(self.datasets)}")

    def _loader(self, split: str, sampler: Sampler, *, train: bool) -> DataLoader:
        workers = self.num_workers
        pin = torch.cuda.is_available() if self.pin_memory is None else bool(self.pin_memory)
        return DataLoader(
            self.datasets[split], batch_size=self.batch_size, sampler=RankShardedSampler(sampler),
            collate_fn=collate, num_workers=workers, pin_memory=pin, drop_last=train and self.drop_last,
            persistent_workers=self.persistent_workers and workers > 0, worker_init_fn=_worker_init,
            prefetch_factor=self.prefetch_factor if workers > 0 else None,
        )

    def train_sampler(self) -> BalancedPairSampler:
        """This rank's training sampler (weights of sources without training pairs set to zero, with a warning)."""
        self._require_setup("train")
        world, rank = self._world()
        weights = self.weights.copy()
        empty = [s.name for s, idx, w in zip(self.sources, self.indices["train"], weights) if len(idx) == 0 and w > 0]
        if empty:
            log.warning("sources %s have no training pairs (episodes shorter than k+1 frames?): not sampled", empty)
            weights[[self.source_names.index(n) for n in empty]] = 0.0
        if weights.sum() <= 0:
            raise ValueError(f"no source has training pairs: {self.source_names} (goal_offset_s="
                             f"{self.goal_offset_s} s may exceed the episodes)")
        sampler = BalancedPairSampler(self.indices["train"], weights, self.samples_per_epoch, seed=self.seed,
                                      num_replicas=world, rank=rank, balance=self.balance)
        trainer = getattr(self, "trainer", None)
        if trainer is not None:
            sampler.set_epoch(int(trainer.current_epoch))
        return sampler

    def eval_sampler(self, split: str) -> SequentialPairSampler:
        self._require_setup(split)
        world, rank = self._world()
        # A fixed seeded order: every pair once, batches mixing sources and episodes (see SequentialPairSampler).
        return SequentialPairSampler(self.indices[split], num_replicas=world, rank=rank, shuffle_seed=self.split_seed,
                                     max_total=self.eval_samples)

    def train_dataloader(self) -> DataLoader:
        loader = self._loader("train", self.train_sampler(), train=True)
        if self._train_batches:  # resumed mid-epoch (load_state_dict): skip what the checkpointed run consumed
            loader.sampler.resume_at(self._train_epoch, self._train_batches * self.batch_size)
        return loader

    def pair_dataloader(self, split: str = "train") -> DataLoader:
        """Every pair of ``split`` once (this rank's share), in id order, nothing dropped: for a pass that
        precomputes something per pair (the stage-2 code cache, :meth:`VLAModule.prefill_code_cache`)."""
        self._require_setup(split)
        world, rank = self._world()
        return self._loader(split, SequentialPairSampler(self.indices[split], num_replicas=world, rank=rank),
                            train=False)

    def val_dataloader(self) -> DataLoader | list[DataLoader]:
        """The validation split's loader; with a denoised split, ``[val, denoised]`` (dataloader_idx 0 and 1)."""
        loaders = [self._loader(s, self.eval_sampler(s), train=False) for s in ("val", "denoised")
                   if s in self.datasets]
        return loaders[0] if len(loaders) == 1 else loaders

    def test_dataloader(self) -> DataLoader:
        """The probe's test split; stage 1/2 have none and test on the validation split."""
        split = "test" if self.data_stage == "probe" else "val"
        return self._loader(split, self.eval_sampler(split), train=False)

    # ------------------------------------------------------------------------------------------------ device
    def make_geometry(self, batch: SampleBatch, *, train: bool) -> Batch:
        """Collated batch (on any device) -> the docs/design.md §3 contract; `train` turns on PairAugment. Stage 2: the
        VLA's inputs with that contract (at the stage-1 tokenizer's image size and views) under ``"stage1"``."""
        if self.cloud_builder is None:
            self.setup()
        if self.data_stage != "stage2":
            return self.cloud_builder(batch, train=train)
        if self.stage2_batcher is None:
            self._setup_stage2()
        gen = self.cloud_builder.generator(batch["joints"].device) if train else None
        out = self.stage2_batcher(batch, train=train, generator=gen)
        codes = None if self.code_lookup is None else self.code_lookup(batch)
        if codes is not None:  # every pair's codes are cached: the stage-1 view is not built at all
            out["code_targets"] = codes
        else:
            out["stage1"] = self.cloud_builder(self._stage1_view(batch), train=train)
        return out

    # ------------------------------------------------------------------------------------------------ stage 2
    def _stage1_view(self, batch: SampleBatch) -> SampleBatch:
        """The batch with its images resized and view slots padded to the stage-1 tokenizer's contract."""
        want = self.stage2_config.get("stage1_input") or {}
        size = tuple(int(x) for x in want.get("image_size", self.image_size))
        views = int(want.get("num_views", self.num_views))
        image, mask = batch["image"], batch["image_mask"]
        B, P, V, C, H, W = image.shape
        if views < V:
            raise ValueError(f"stage 2: the stage-1 tokenizer takes {views} views, the data has {V}")
        if (H, W) != size:
            x = torch.nn.functional.interpolate(image.reshape(B * P * V, C, H, W).float(), size=size,
                                                mode="bilinear", antialias=True, align_corners=False)
            image = x.round_().clamp_(0, 255).to(torch.uint8).reshape(B, P, V, C, *size)
        if views > V:
            image = torch.cat([image, image.new_zeros(B, P, views - V, C, *size)], dim=2)
            mask = torch.cat([mask, mask.new_zeros(B, views - V)], dim=1)
        return {**batch, "image": image, "image_mask": mask}

    def _setup_stage2(self) -> None:
        from gala_exp.processors.stage2 import ActionNormalizer, GR1VideoTransform, Stage2Batcher, embodiment_slots

        state_keys, action_keys = self.stage2_keys()
        meta = self._stage2_metadata
        relative = bool(self.stage2_config.get("relative_actions", False))
        embs = sorted({s.embodiment.name for s in self.sources if s.action_key is not None})
        if len(embs) != 1:
            raise ValueError(f"stage 2: actions from several embodiments {embs} need one normaliser each; this "
                             "version normalises one embodiment's actions (mix others in as action-free sources)")
        if meta is not None and embs[0] in meta:
            if bool(meta[embs[0]].get("relative_actions", False)) != relative:
                want, got = ("relative", "absolute") if relative else ("absolute", "relative")
                raise ValueError(f"stage 2: the restored statistics are for {got} chunks, the data config asks for "
                                 f"{want} ones")
            norm = ActionNormalizer.from_dict(meta[embs[0]]["action"])
            if [tuple(k) for k in norm.keys] != [tuple(k) for k in action_keys]:
                raise ValueError(f"stage 2: the restored normaliser's keys {norm.keys} are not the data's "
                                 f"{action_keys}")
        else:
            actions, mask = self.action_statistics("train", relative=relative)
            norm = ActionNormalizer.fit(actions, mask, action_keys,
                                        min_std=float(self.stage2_config.get("min_std", 1e-6)))
        slots = embodiment_slots(self.embodiment_names)
        base = dict(self.stage2_config.get("video") or {})
        video = GR1VideoTransform(**base)
        videos = {}
        for name, over in dict(self.stage2_config.get("video_by_embodiment") or {}).items():
            if name not in self.embodiment_names:
                raise ValueError(f"stage2.video_by_embodiment: unknown embodiment {name!r}; the vocabulary is "
                                 f"{list(self.embodiment_names)}")
            if name == embs[0]:
                raise ValueError(f"stage2.video_by_embodiment: {name!r} is the embodiment with actions, whose frames "
                                 "stage2.video frames (the policy crops as the checkpoint's video says)")
            videos[self.embodiment_names.index(name)] = GR1VideoTransform(**{**base, **dict(over or {})})
        self.stage2_batcher = Stage2Batcher(state_keys, norm, slots, video=video, relative=relative, videos=videos)
        self._stage2_metadata = {embs[0]: {"embodiment_id": slots[self.embodiment_names.index(embs[0])],
                                           "action": norm.to_dict(),
                                           "state_keys": [[k, d] for k, d in state_keys],
                                           "state_encoding": "sin_cos", "action_horizon": self.action_horizon,
                                           "video": video.to_dict(), "relative_actions": relative}}

    def stage2_metadata(self) -> dict[str, Any]:
        """Per embodiment with actions: its head slot, the action normaliser (``ActionNormalizer.to_dict``) and
        the state keys — what a checkpoint must carry to turn its normalised outputs back into joint targets."""
        if self.data_stage != "stage2":
            raise ValueError("stage2_metadata: this datamodule is not in stage 2")
        if self.stage2_batcher is None:
            self.setup()
            self._setup_stage2()
        return json.loads(json.dumps(self._stage2_metadata))

    def load_stage2_metadata(self, metadata: Mapping[str, Any]) -> None:
        """Use a checkpoint's statistics instead of fitting them (call before the first batch)."""
        self._stage2_metadata = json.loads(json.dumps(dict(metadata)))
        self.stage2_batcher = None

    def on_after_batch_transfer(self, batch: Any, dataloader_idx: int) -> Any:
        trainer = getattr(self, "trainer", None)
        train = bool(trainer is not None and trainer.training)
        if train:
            self._count_training_batch(int(trainer.current_epoch), batch["joints"].device)
        return self.make_geometry(batch, train=train)

    def _count_training_batch(self, epoch: int, device: torch.device) -> None:
        if epoch != self._train_epoch:
            self._train_epoch, self._train_batches = epoch, 0
        self._train_batches += 1
        self._train_device = device
        if self._pending_generator is not None:
            saved_on, state = self._pending_generator
            self._pending_generator = None
            if self.cloud_builder is None:
                self.setup()
            if saved_on == str(device):
                self.cloud_builder.generator(device).set_state(state)
            else:  # a CPU generator's state means nothing to a CUDA one (and back): the draws restart from the seed
                log.warning("resumed on %s from a checkpoint whose point draws ran on %s: the training generator "
                            "restarts from its seed", device, saved_on)

    # ------------------------------------------------------------------------------------------------ resume
    def state_dict(self) -> dict[str, Any]:
        """What an exact resume needs (module docstring): the training epoch, its batches consumed so far, and the
        on-device training generator's state (as a CPU uint8 tensor) with its device."""
        state: dict[str, Any] = {"train_epoch": self._train_epoch, "train_batches": self._train_batches}
        if self._stage2_metadata is not None:  # a resumed stage 2 keeps its fitted normaliser
            state["stage2_metadata"] = self._stage2_metadata
        if self._train_device is not None and self.cloud_builder is not None:
            gen = self.cloud_builder.generator(self._train_device)
            state["generator"] = {"device": str(self._train_device), "rank": self._world()[1],
                                  "state": gen.get_state().cpu()}
        return state

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s: the next training loader skips the consumed batches of the saved epoch;
        the generator state is applied at the first training batch (when its device is known)."""
        if state_dict.get("stage2_metadata") is not None:
            self.load_stage2_metadata(state_dict["stage2_metadata"])
        self._train_epoch = int(state_dict.get("train_epoch", 0))
        self._train_batches = int(state_dict.get("train_batches", 0))
        gen = state_dict.get("generator")
        self._pending_generator = None
        if gen is not None and int(gen.get("rank", 0)) == self._world()[1]:
            self._pending_generator = (str(gen["device"]), gen["state"])
        elif gen is not None:  # Lightning saves rank 0's state only; every rank's batch count is the same
            log.warning("resumed rank %d from rank %d's datamodule state: its point-draw generator restarts from "
                        "its seed (the sampler position is restored)", self._world()[1], int(gen["rank"]))

    def __str__(self) -> str:
        # Lightning's __str__ builds every dataloader (which would set up, even build, the corpus): stay inert.
        return repr(self)

    def __repr__(self) -> str:
        return (f"GalaDataModule(stage={self.data_stage!r}, sources={list(self.source_names)}, "
                f"image_size={self.image_size}, num_views={self.num_views}, num_points={self.num_points}, "
                f"batch_size={self.batch_size})")

