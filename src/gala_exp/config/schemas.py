"""Structured-config schemas (Hydra ConfigStore dataclasses) for the config groups users edit most.

A schema fixes a group's keys and their types: a typo'd key in a YAML file or a command-line override is an error
that names the key, and a value of the wrong type (`seed=abc`) is an error that names the key and the type. The
schemas are registered under the names the YAML files' defaults lists use:

    root_schema                  conf/config.yaml          the run's own keys (seed, ckpt_path, ...); open to groups
    stage/stage_schema           conf/stage/*.yaml         optimiser, loss weights and the stage's recipe numbers
    recipe/stage1_schema         conf/recipe/stage1_*.yaml the stage-1 switches the model's parts read
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf


@dataclass
class RootConfig:
    """The keys of conf/config.yaml itself. The group nodes (data, model, ...) and the experiments' own nodes
    (publish, probe, ...) are not listed: the root stays open to them (Hydra closes the composed config)."""

    seed: int = 42
    ckpt_path: Optional[str] = None
    test: bool = False
    zoo: Optional[str] = None
    torch_threads: Optional[int] = None
    task_name: str = MISSING


@dataclass
class LossWeights:
    """Stage loss coefficients (Table VI; LatentActionModule.DEFAULT_LOSS_WEIGHTS names each)."""

    forward: float = MISSING
    backward: float = MISSING
    chamfer: float = MISSING
    visual: float = MISSING
    keypoints: float = MISSING
    native: float = MISSING
    vq: float = MISSING
    commitment: float = MISSING


@dataclass
class Augment:
    """Pair-consistent point-cloud augmentation ranges the data configs read (Table VI)."""

    rot_deg: float = MISSING
    scale: List[float] = MISSING
    trans: float = MISSING


@dataclass
class StageConfig:
    """A training stage: what the model optimises and the stage's recipe numbers the trainer and data configs read.
    `optimizer` and `scheduler` are `_partial_` `_target_` nodes (any keyword arguments); `callbacks` are the
    post-fit checks the stage chooses (name -> `_target_` node)."""

    name: str = MISSING
    optimizer: Any = MISSING
    scheduler: Any = None
    loss_weights: LossWeights = MISSING
    augment: Augment = MISSING
    batch_size: int = MISSING
    num_gpus: int = MISSING
    effective_batch_size: int = MISSING
    precision: Any = MISSING  # Lightning accepts strings ("bf16-mixed") and integers (32)
    gradient_clip_val: Optional[float] = None
    max_steps: int = MISSING
    callbacks: Dict[str, Any] = field(default_factory=dict)


@dataclass
class Stage1Recipe:
    """The stage-1 switches read by the model's parts (`${recipe.<key>}`); every recipe file states each of them.
    recipe=stage1_paper has the paper's values (App. E-a, Table VI) or off; recipe=stage1_cpu the mini corpus's."""

    motion_tokens: bool = MISSING               # conf/transformer: + LayerNorm(goal - start) tokens
    point_decoder_start_tokens: bool = MISSING  # conf/model/geometry/points_shared: decoder reads start tokens
    point_decoder_latent_norm: bool = MISSING   # conf/model/geometry/points_shared: LayerNorm the latent
    cosine_codes: bool = MISSING                # conf/codebook/vq: cosine instead of Euclidean lookup
    dead_code_threshold: int = MISSING          # conf/codebook/vq: steps without use before a code restarts
    visual_entropy_weight: float = MISSING      # conf/model/base: visual code-usage regulariser
    geometric_entropy_weight: float = MISSING   # conf/model/base: geometric code-usage regulariser
    visual_decoder_film: bool = MISSING         # conf/decoder/visual: FiLM every patch from the latent
    visual_encoder_frozen: bool = MISSING       # conf/encoder/visual/conv_small: frozen at its seeded init
    visual_encoder_channels: Optional[List[int]] = MISSING  # conf/encoder/visual/conv_small: stage widths


def register_schemas() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent); call it before Hydra composes conf/config.yaml."""
    cs = ConfigStore.instance()
    root = OmegaConf.structured(RootConfig)
    OmegaConf.set_struct(root, False)  # typed root keys, but groups and experiments add their own nodes
    cs.store(name="root_schema", node=root)
    cs.store(group="stage", name="stage_schema", node=StageConfig)
    cs.store(group="recipe", name="stage1_schema", node=Stage1Recipe)
