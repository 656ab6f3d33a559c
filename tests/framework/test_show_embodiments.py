"""experiment=show_embodiments: the picture of every embodiment's canonical cloud, through gala_exp.tasks.main."""

import json

import numpy as np
import torch
from PIL import Image

from gala_exp import embodiments, tasks
from gala_exp.eval.viz import embodiment_clouds


def test_show_embodiments_writes_png_and_metrics(cfg_factory, tmp_path):
    cfg = cfg_factory(["experiment=show_embodiments", "task.names=[robotiq_2f85,human_hand,xhand]",
                       "task.num_configs=2", "task.num_points=256"])
    metrics = tasks.main(cfg)
    png = tmp_path / "out" / "embodiments.png"
    img = np.asarray(Image.open(png).convert("L"))
    assert img.shape[0] > 200 and img.shape[1] > 200 and img.std() > 5  # a real picture, not blank
    record = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert record["status"] == "ok"
    assert record["metrics"]["rows"] == 3  # robotiq (right) + human (left, right)
    assert metrics["skipped"] == ["xhand"]  # no URDF ships offline: skipped with its reason, not dropped


def test_clouds_match_the_registry(monkeypatch):
    rows, _ = embodiment_clouds(["panda_gripper"], num_configs=3, num_points=1024, progress=False)
    (label, cells), = rows
    assert label == "panda_gripper (right)"
    ee = embodiments.get("panda_gripper").end_effectors["right"]
    lo, hi = ee.joint_limits[:, 0], ee.joint_limits[:, 1]
    q = torch.stack([lo, hi])
    rot = embodiments.get("panda_gripper").canonical_rotation["right"]
    # each drawn cloud is 1024 distinct points of the registry's posed bank (4 x 1024 points, App. A-b's resample)
    bank = ee.posed_bank(q) @ rot.T.to(torch.float32)
    for cell, posed in ((cells[0][1], bank[0]), (cells[-1][1], bank[1])):
        assert cell.shape == (1024, 3)
        d, idx = torch.cdist(torch.as_tensor(cell).double(), posed.double()).min(dim=-1)
        assert float(d.max()) < 1e-6 and torch.unique(idx).numel() == 1024
