"""Dataset mixtures: the sources of a run and their sampling weights (docs/design.md §4; App. F, Table VIII).

A `SourceSpec` describes one source — where it lives, which embodiment produced it, how its cameras map to the
batch's view slots — and a `Mixture` turns a list of them into normalised source weights for
`BalancedPairSampler`:

- "frames": proportional to each source's frame count (Table VIII for stage 1). *Reading*: the appendix gives the
  frame counts but not the sampling rule; weighting sources by their share of frames, then balancing tasks and
  episodes inside a source, is ours.
- "uniform": equal per source (stage 2, "uniform sampling weights across tasks", with one source per RoboCasa
  task dataset).
- "explicit": each spec's `weight`.

Nothing here reads a dataset; `Mixture.available()` only checks that roots exist.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

__all__ = [
    "LEROBOT_VERSIONS",
    "TABLE_VIII",
    "TABLE_VIII_EMBODIMENTS",
    "TABLE_VIII_TOTAL_FRAMES",
    "WEIGHTINGS",
    "Mixture",
    "SourceSpec",
    "TableVIIIRow",
]

WEIGHTINGS = ("frames", "uniform", "explicit")
LEROBOT_VERSIONS = ("v2.0", "v2.1", "v3.0")


class TableVIIIRow(NamedTuple):
    """One row of Table VIII as printed: dataset, embodiment label, frames over all retained camera streams."""

    dataset: str
    embodiment: str
    frames: int


# App. F, Table VIII: "frame counts are computed over all retained camera streams after preprocessing".
TABLE_VIII: tuple[TableVIIIRow, ...] = (
    TableVIIIRow("DROID", "Gripper", 27_044_326),
    TableVIIIRow("EgoDex", "Human hand", 15_649_158),
    TableVIIIRow("HOI4D", "Human hand", 891_600),
    TableVIIIRow("RoboCasa-GR1", "RoboCasa hand", 5_820_277),
    TableVIIIRow("V2R-Robot", "XHand", 987_915),
    TableVIIIRow("V2R-Human", "Human hand", 231_727),
)
TABLE_VIII_TOTAL_FRAMES = 50_625_003  # the table's printed total

# Table VIII's embodiment labels -> our embodiment registry (docs/design.md §7). *Reading*: DROID's "Gripper" is the
# Franka's Robotiq 2F-85; "RoboCasa hand" is the GR-1's Fourier hand.
TABLE_VIII_EMBODIMENTS: dict[str, str] = {
    "DROID": "robotiq_2f85",
    "EgoDex": "human_hand",
    "HOI4D": "human_hand",
    "RoboCasa-GR1": "gr1_fourier",
    "V2R-Robot": "xhand",
    "V2R-Human": "human_hand",
}


def _number(value: Any, what: str, *, integer: bool = False) -> float | int:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    if not math.isfinite(float(value)) or value < 0:
        raise ValueError(f"{what} must be finite and >= 0, got {value!r}")
    if integer:
        if float(value) != int(value):
            raise ValueError(f"{what} must be an integer, got {value!r}")
        return int(value)
    return float(value)


@dataclass(frozen=True)
class SourceSpec:
    """One source of a mixture.

    Attributes:
        name: unique within a mixture (e.g. "droid"); also the `EpisodeTable.name` of the source.
        embodiment: embodiment registry name ("robotiq_2f85", "human_hand", "gr1_fourier", "xhand", "inspire",
            ...), resolved by the DataModule.
        root: local dataset root, or None for a source that is described but not present on this machine.
        weight: explicit weight (>= 0) for weighting="explicit".
        frames: frame count (>= 0) for weighting="frames", e.g. Table VIII's.
        cameras: camera key -> view slot (>= 0), e.g. {"observation.images.exterior_1_left": 0,
            "observation.images.wrist_left": 1}; two cameras may not share a slot.
        version: expected LeRobot `codebase_version` ("v2.0", "v2.1", "v3.0"), a hint the reader checks; None
            leaves it to `meta/info.json`.
        state_key, action_key: optional feature keys (e.g. "observation.state", "action"); None = the reader's
            default for the embodiment.
        fps: optional expected fps, checked against the dataset's by the DataModule.
    """

    name: str
    embodiment: str
    root: str | Path | None = None
    weight: float | None = None
    frames: int | None = None
    cameras: Mapping[str, int] = field(default_factory=dict)
    version: str | None = None
    state_key: str | None = None
    action_key: str | None = None
    fps: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"SourceSpec: name must be a non-empty string, got {self.name!r}")
        what = f"SourceSpec {self.name!r}"
        if not isinstance(self.embodiment, str) or not self.embodiment:
            raise ValueError(f"{what}: embodiment must be a non-empty registry name, got {self.embodiment!r}")
        if self.root is not None:
            if not isinstance(self.root, (str, Path)) or str(self.root) == "":
                raise ValueError(f"{what}: root must be a path or None, got {self.root!r}")
            object.__setattr__(self, "root", Path(self.root))
        if self.weight is not None:
            object.__setattr__(self, "weight", _number(self.weight, f"{what}: weight"))
        if self.frames is not None:
            object.__setattr__(self, "frames", _number(self.frames, f"{what}: frames", integer=True))
        if self.fps is not None:
            fps = _number(self.fps, f"{what}: fps")
            if fps <= 0:
                raise ValueError(f"{what}: fps must be > 0, got {self.fps!r}")
            object.__setattr__(self, "fps", fps)
        if not isinstance(self.cameras, Mapping):
            raise ValueError(f"{what}: cameras must map camera key -> view slot, got {type(self.cameras).__name__}")
        cameras: dict[str, int] = {}
        for key, slot in self.cameras.items():
            if not isinstance(key, str) or not key:
                raise ValueError(f"{what}: camera keys must be non-empty strings, got {key!r}")
            cameras[key] = _number(slot, f"{what}: view slot of camera {key!r}", integer=True)
        slots = list(cameras.values())
        if len(set(slots)) != len(slots):
            clash = sorted({s for s in slots if slots.count(s) > 1})
            raise ValueError(f"{what}: cameras {cameras} share view slots {clash}")
        object.__setattr__(self, "cameras", cameras)
        if self.version is not None and self.version not in LEROBOT_VERSIONS:
            raise ValueError(f"{what}: version must be one of {LEROBOT_VERSIONS} or None, got {self.version!r}")
        for key in ("state_key", "action_key"):
            value = getattr(self, key)
            if value is not None and (not isinstance(value, str) or not value):
                raise ValueError(f"{what}: {key} must be a non-empty string or None, got {value!r}")

    @property
    def present(self) -> bool:
        """True when `root` is set and exists on this machine."""
        return self.root is not None and Path(self.root).exists()

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], *, name: str | None = None) -> SourceSpec:
        """From a plain mapping (dict or OmegaConf DictConfig); `name` fills a missing "name" key.

        Unknown keys raise ValueError (a typo in a config must not be ignored).
        """
        if not isinstance(cfg, Mapping):
            raise ValueError(f"SourceSpec.from_config: expected a mapping, got {type(cfg).__name__}")
        data = {str(k): v for k, v in cfg.items()}
        if name is not None:
            if "name" in data and data["name"] != name:
                raise ValueError(f"SourceSpec.from_config: key {name!r} holds a source named {data['name']!r}")
            data["name"] = name
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        label = data.get("name", "<unnamed>")
        if unknown:
            raise ValueError(f"SourceSpec {label!r}: unknown keys {unknown}; known keys are {sorted(known)}")
        for required in ("name", "embodiment"):
            if data.get(required) is None:
                raise ValueError(f"SourceSpec {label!r}: missing {required!r}")
        if data.get("cameras") is None:
            data["cameras"] = {}
        elif isinstance(data["cameras"], Mapping):
            data["cameras"] = {str(k): v for k, v in data["cameras"].items()}
        return cls(**data)


class Mixture:
    """Sources with normalised weights (S = number of sources).

    Args:
        sources: S SourceSpecs with distinct names.
        weighting: "frames", "uniform" or "explicit" (see the module docstring).

    Attributes:
        sources: tuple of the S specs, in the given order (the sampler's source order).
        weights: (S,) float64, >= 0, summing to 1.
    """

    def __init__(self, sources: Sequence[SourceSpec], weighting: str = "frames") -> None:
        sources = tuple(sources)
        if not sources:
            raise ValueError("Mixture: no sources")
        for i, s in enumerate(sources):
            if not isinstance(s, SourceSpec):
                raise TypeError(f"Mixture: source {i} must be a SourceSpec, got {type(s).__name__}")
        names = [s.name for s in sources]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"Mixture: duplicate source names {dup}")
        if weighting not in WEIGHTINGS:
            raise ValueError(f"Mixture: unknown weighting {weighting!r}; choose one of {WEIGHTINGS}")
        if weighting == "uniform":
            raw = np.ones(len(sources))
        else:
            attr = "frames" if weighting == "frames" else "weight"
            missing = [s.name for s in sources if getattr(s, attr) is None]
            if missing:
                raise ValueError(f"Mixture: weighting={weighting!r} needs {attr!r} for sources {missing}")
            raw = np.array([float(getattr(s, attr)) for s in sources])
        if raw.sum() <= 0:
            raise ValueError(f"Mixture: weighting={weighting!r} gives a zero total over {names}")
        weights = raw / raw.sum()
        weights.setflags(write=False)
        self.sources = sources
        self.weighting = weighting
        self.weights = weights

    @classmethod
    def from_config(
        cls,
        sources: Sequence[Mapping[str, Any]] | Mapping[str, Mapping[str, Any]],
        weighting: str = "frames",
    ) -> Mixture:
        """From plain config: a list of mappings with a "name" key, or a mapping name -> spec mapping.

        Accepts dicts/lists and OmegaConf DictConfig/ListConfig (Mapping / Sequence); `SourceSpec`s pass through.
        """
        if isinstance(sources, Mapping):
            specs = [s if isinstance(s, SourceSpec) else SourceSpec.from_config(s, name=str(k))
                     for k, s in sources.items()]
        elif isinstance(sources, Sequence) and not isinstance(sources, (str, bytes)):
            specs = [s if isinstance(s, SourceSpec) else SourceSpec.from_config(s) for s in sources]
        else:
            raise ValueError(
                f"Mixture.from_config: expected a list or mapping of sources, got {type(sources).__name__}"
            )
        return cls(specs, weighting=weighting)

    @classmethod
    def table_viii(
        cls,
        roots: Mapping[str, str | Path | None] | None = None,
        weighting: str = "frames",
    ) -> Mixture:
        """Table VIII's six sources with their frame counts and registry embodiments.

        `roots` maps a Table VIII dataset name ("DROID", ...) to its local root; absent names get root None.
        Camera mappings are left empty for the data config to fill.
        """
        roots = dict(roots or {})
        unknown = sorted(set(roots) - {r.dataset for r in TABLE_VIII})
        if unknown:
            raise KeyError(f"Mixture.table_viii: {unknown} are not Table VIII datasets")
        return cls(
            [SourceSpec(name=r.dataset, embodiment=TABLE_VIII_EMBODIMENTS[r.dataset], frames=r.frames,
                        root=roots.get(r.dataset)) for r in TABLE_VIII],
            weighting=weighting,
        )

    # ------------------------------------------------------------------ views
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.sources)

    def weight_of(self, name: str) -> float:
        return float(self.weights[self.index(name)])

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"Mixture has no source {name!r}; sources are {list(self.names)}") from None

    def subset(self, names: Sequence[str]) -> Mixture:
        """A mixture of the named sources, in the given order, weights renormalised by the same weighting."""
        return Mixture([self.sources[self.index(n)] for n in names], weighting=self.weighting)

    def available(self) -> tuple[Mixture, tuple[str, ...]]:
        """(mixture of the sources whose root exists, names of the absent ones). ValueError if none is present."""
        present = [s.name for s in self.sources if s.present]
        absent = tuple(s.name for s in self.sources if not s.present)
        if not present:
            raise ValueError(f"Mixture: none of the sources {list(self.names)} has a root on this machine")
        return self.subset(present), absent

    def with_frames(self, frames: Mapping[str, int]) -> Mixture:
        """Replace frame counts by name (e.g. counted from the local copies), keeping the weighting."""
        unknown = sorted(set(frames) - set(self.names))
        if unknown:
            raise KeyError(f"Mixture.with_frames: no sources {unknown}")
        return Mixture([replace(s, frames=frames.get(s.name, s.frames)) for s in self.sources], self.weighting)

    def __len__(self) -> int:
        return len(self.sources)

    def __iter__(self) -> Iterator[SourceSpec]:
        return iter(self.sources)

    def __getitem__(self, key: int | str) -> SourceSpec:
        return self.sources[self.index(key)] if isinstance(key, str) else self.sources[key]

    def __repr__(self) -> str:
        body = ", ".join(f"{n}={w:.4f}" for n, w in zip(self.names, self.weights))
        return f"Mixture(weighting={self.weighting!r}, {body})"
