"""What a LeRobot dataset folder is: `meta/info.json`, its `codebase_version`, the columns every dataset has, and the
records the reader makes of the episode table.

The version is checked before anything else of a dataset is read (a format we do not know is refused by name, not
misread); `layouts.py` answers where each version keeps its files.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = [
    "DEFAULT_CHUNKS_SIZE",
    "DEFAULT_DATA_FILE_SIZE_IN_MB",
    "DEFAULT_FEATURES",
    "DEFAULT_VIDEO_FILE_SIZE_IN_MB",
    "INFO_PATH",
    "SUPPORTED_VERSIONS",
    "EpisodeInfo",
    "LeRobotFormatError",
    "VideoSpan",
    "check_version",
    "read_json",
    "resolve_root",
]

SUPPORTED_VERSIONS = ("v2.0", "v2.1", "v3.0")
INFO_PATH = "meta/info.json"

# Columns lerobot adds to every dataset, in the order (and dtypes) lerobot 0.4.4 writes them.
DEFAULT_FEATURES: dict[str, dict] = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
# lerobot's defaults (lerobot/datasets/utils.py): 1000 files per chunk, 100 MB data / 200 MB video files.
DEFAULT_CHUNKS_SIZE = 1000
DEFAULT_DATA_FILE_SIZE_IN_MB = 100.0
DEFAULT_VIDEO_FILE_SIZE_IN_MB = 200.0
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


class LeRobotFormatError(ValueError):
    """The files exist but are not a LeRobot dataset we can read: unsupported version, corrupt or inconsistent."""


@dataclass(frozen=True)
class VideoSpan:
    """Where one episode of one camera lives: the mp4 and the episode's time range inside it (seconds).

    v2.x: one file per episode, `from_timestamp` 0. v3.0: a file holds several episodes back to back.
    """

    path: Path
    from_timestamp: float
    to_timestamp: float | None


@dataclass(frozen=True)
class EpisodeInfo:
    """One row of the per-episode table. Global frame indices are `[dataset_from_index, dataset_to_index)`."""

    episode_index: int
    length: int
    dataset_from_index: int
    dataset_to_index: int
    tasks: tuple[str, ...]
    data_path: Path
    data_row: int  # row of the episode's first frame in `data_path` (0 in v2.x)
    videos: Mapping[str, VideoSpan] = field(default_factory=dict)


def read_json(path: Path) -> Any:
    """A JSON file's content; corrupt JSON -> LeRobotFormatError naming the file."""
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise LeRobotFormatError(f"corrupt JSON in {path}: {e}") from e


def check_version(root: Path) -> tuple[dict, str]:
    """Read meta/info.json and check its codebase_version before anything else is touched -> (info, version)."""
    info_path = root / INFO_PATH
    if not info_path.is_file():
        raise FileNotFoundError(
            f"{root} is not a LeRobot dataset: {info_path} is missing (a dataset folder holds meta/info.json, "
            "meta/, data/ and usually videos/)"
        )
    info = read_json(info_path)
    version = info.get("codebase_version") if isinstance(info, dict) else None
    if version not in SUPPORTED_VERSIONS:
        hint = " (v1.x: convert it with lerobot's conversion script first)" if str(version).startswith("v1") else ""
        raise LeRobotFormatError(
            f"{info_path}: codebase_version {version!r} is not supported; supported: "
            f"{', '.join(SUPPORTED_VERSIONS)}{hint}"
        )
    return info, version


def resolve_root(root: str | os.PathLike) -> Path:
    """The dataset folder as a Path; a missing folder that looks like a Hub id is refused (no network is used)."""
    path = Path(root).expanduser()
    if not path.exists():
        if isinstance(root, str) and _HUB_ID.match(root):
            raise ValueError(
                f"{root!r} is not an existing folder and looks like a Hugging Face Hub id; gala_exp does not use "
                f"the network. Download the dataset yourself (e.g. `huggingface-cli download --repo-type dataset "
                f"{root} --local-dir <dir>`) and pass the local folder that contains meta/info.json."
            )
        raise FileNotFoundError(f"dataset folder not found: {path} (expected a folder containing {INFO_PATH})")
    if not path.is_dir():
        raise NotADirectoryError(f"dataset root must be a folder containing {INFO_PATH}, got file {path}")
    return path
