"""The stage-2 datamodule's action normaliser (fitted at setup on the training split) equals statistics computed
independently: the parquet files read with pyarrow, each key's columns cut with the dataset's own
meta/modality.json, mean and population std with numpy over every frame of the training episodes."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.data.datamodule import GalaDataModule
from gala_exp.synth.sample_datasets import make_gr1_v20

ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]


def test_the_fitted_statistics_are_the_parquets(tmp_path):
    gr1 = make_gr1_v20(tmp_path / "ds", episodes=6, length=40, image_hw=(64, 64))
    src = {"gr1": {"embodiment": "gr1_fourier", "root": str(gr1.root), "cameras": {"ego_view": 0},
                   "state_groups": ORDER, "action_groups": ORDER}}
    dm = GalaDataModule(src, stage="stage2", image_size=(64, 64), num_views=1, num_points=256, batch_size=4,
                        num_workers=0, state_dim=29, action_dim=29, goal_offset_s=0.4, val_fraction=0.34,
                        min_val_episodes=1, augment=None, seed=0,
                        stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}})
    dm.setup()
    meta = dm.stage2_metadata()["gr1_fourier"]["action"]
    train = set(dm.splits["gr1"]["train"].tolist())
    assert 0 < len(train) < 6  # the validation episodes are left out of the fit

    root = gr1.root
    ranges = json.loads((root / "meta" / "modality.json").read_text())["action"]
    rows = []
    for f in sorted((root / "data").rglob("episode_*.parquet")):
        table = pq.read_table(f, columns=["action", "episode_index"])
        episode = set(table.column("episode_index").to_pylist())
        assert len(episode) == 1
        if episode.pop() in train:
            rows.append(np.asarray(table.column("action").to_pylist(), dtype=np.float64))
    actions = np.concatenate(rows)
    assert actions.shape[1] == 44 and actions.shape[0] == 40 * len(train)
    for key in ORDER:
        cols = actions[:, ranges[key]["start"]:ranges[key]["end"]]
        np.testing.assert_allclose(meta["mean"][key], cols.mean(0), rtol=1e-6, atol=1e-9, err_msg=key)
        np.testing.assert_allclose(meta["std"][key], cols.std(0), rtol=1e-6, atol=1e-9, err_msg=key)
    # the statistics differ between keys (a key read from another's columns would not pass)
    assert not np.allclose(meta["mean"]["left_arm"], meta["mean"]["right_arm"])
