"""The layout objects of `gala_exp.lerobot.layouts`: one per version, shared by the reader and the writer, and
what they answer is what lands on disk (templates, parquet list type, camera encoding key, metadata files)."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from gala_exp.lerobot import SUPPORTED_VERSIONS, LeRobotWriter, open_dataset
from gala_exp.lerobot.layouts import V2Layout, V3Layout, layout_for

CAMERA = "observation.images.front"
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": [3], "names": ["a", "b", "c"]},
    CAMERA: {"dtype": "video", "shape": [16, 16, 3], "names": ["height", "width", "channel"]},
}
METADATA = {  # files only that version's layout writes
    "v2.0": {"meta/episodes.jsonl", "meta/tasks.jsonl", "meta/stats.json"},
    "v2.1": {"meta/episodes.jsonl", "meta/tasks.jsonl", "meta/episodes_stats.jsonl"},
    "v3.0": {"meta/tasks.parquet", "meta/stats.json", "meta/episodes/chunk-000/file-000.parquet"},
}


@pytest.mark.parametrize("version", SUPPORTED_VERSIONS)
def test_layout_answers_match_the_written_files(tmp_path, version):
    layout = layout_for(version)
    assert isinstance(layout, V3Layout if version == "v3.0" else V2Layout) and layout.version == version
    root = tmp_path / version
    rng = np.random.default_rng(0)
    with LeRobotWriter.create(root, fps=10, features=FEATURES, version=version, show_progress=False) as w:
        assert w.layout is layout
        for n in (5, 7):
            w.add_episode({"observation.state": rng.normal(size=(n, 3)).astype(np.float32)},
                          {CAMERA: rng.integers(0, 255, size=(n, 16, 16, 3), dtype=np.uint8)}, task="move")
    info = json.loads((root / "meta" / "info.json").read_text())
    assert (info["data_path"], info["video_path"]) == (layout.data_path, layout.video_path)
    video_key, _ = layout.video_info_entry({})
    assert video_key in info["features"][CAMERA]
    files = {str(p.relative_to(root)) for p in root.rglob("*") if p.is_file()}
    assert METADATA[version] <= files
    foreign = set().union(*METADATA.values()) - METADATA[version]
    assert not foreign & files, foreign & files
    ds = open_dataset(root)
    assert ds.layout is layout and ds.num_episodes == 2 and ds.tasks == {0: "move"}
    for ep in ds.episodes:
        assert ep.data_path.is_file() and ep.videos[CAMERA].path.is_file()
        hf = json.loads(pq.read_schema(ep.data_path).metadata[b"huggingface"])
        assert hf["info"]["features"]["observation.state"]["_type"] == layout.hf_list_type


def test_unknown_version_is_refused_naming_the_supported_ones():
    with pytest.raises(ValueError, match="v3.0"):
        layout_for("v1.6")
    with pytest.raises(ValueError, match="v2.0"):
        V2Layout("v3.0")
