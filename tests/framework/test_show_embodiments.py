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
    expected = ee.point_cloud(q) @ rot.T.to(torch.float32)
    # bank_size == n_points: deterministic, so the drawn clouds are exactly the registry's
    np.testing.assert_allclose(cells[0][1], expected[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(cells[-1][1], expected[1].numpy(), atol=1e-6)
