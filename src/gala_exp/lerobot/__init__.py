"""Read and write LeRobot datasets (codebase v2.0, v2.1, v3.0) with pyarrow and PyAV, without the lerobot package.

Why the project does this itself: `lerobot` cannot share robosuite's environment. Every lerobot release for
Python 3.11 caps torch below 2.11/2.12 and pulls numpy >= 2 (rerun-sdk), while robosuite 1.5.2 pins mink 0.0.5,
which needs numpy < 2; lerobot's dataset module also imports torchvision, which fails beside the torch 2.13 CPU
build (docs/design.md §14). The on-disk format is plain parquet + mp4 + json, so we implement it and prove
compatibility on a dataset lerobot 0.4.4 wrote itself (`tests/artifacts/reference/lerobot_written/`, with the values
lerobot's reader returned), in `tests/data/test_lerobot_io.py`.

::

    format.py    meta/info.json, codebase_version (SUPPORTED_VERSIONS), LeRobotFormatError, the episode records
    layouts.py   V2Layout (v2.0 / v2.1) and V3Layout (v3.0): where tasks, episodes, data and videos live
    reader.py    LeRobotSource, open_dataset, select_groups (GR00T modality.json slices)
    writer.py    LeRobotWriter
    stats.py     compute_episode_stats, aggregate_stats (lerobot's statistics layout)
    fileio.py    atomic writes and reads that name the file they fail on
    video.py     PyAV encode / concatenate / decode of the mp4 files

Reading: `open_dataset(root)` -> `LeRobotSource`, whose `[i]` returns what `lerobot.LeRobotDataset[i]` returns
(float features as float32 tensors, ints as int64, camera frames as float32 (3, H, W) in [0, 1], `task` as the
string), plus `get_frames` / `get_video_frames` for the few frames per episode a training sample needs.
Writing: `LeRobotWriter` (v3.0 by default, or GR00T-style v2.0 / v2.1), atomic file by file, `meta/info.json`
last, so an interrupted write never looks like a valid dataset.
"""

from __future__ import annotations

from gala_exp.lerobot.format import (
    DEFAULT_FEATURES,
    SUPPORTED_VERSIONS,
    EpisodeInfo,
    LeRobotFormatError,
    VideoSpan,
)
from gala_exp.lerobot.reader import LeRobotSource, open_dataset, select_groups
from gala_exp.lerobot.stats import aggregate_stats, compute_episode_stats
from gala_exp.lerobot.video import VideoDecodeError
from gala_exp.lerobot.writer import LeRobotWriter

__all__ = [
    "DEFAULT_FEATURES",
    "SUPPORTED_VERSIONS",
    "EpisodeInfo",
    "LeRobotFormatError",
    "LeRobotSource",
    "LeRobotWriter",
    "VideoDecodeError",
    "VideoSpan",
    "aggregate_stats",
    "compute_episode_stats",
    "open_dataset",
    "select_groups",
]
