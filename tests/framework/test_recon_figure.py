"""recon.png as a reader sees it: every row names its source and embodiment, the start, goal and prediction
of a hand share one equal-aspect box, and a hand without a valid pair is a labelled empty panel, not the zero cloud.

The figure is read through its artists (titles, limits, collections), not its pixels: the model path draws a small
GALA on a synthetic batch with one hand missing in both frames, and the callback path checks that the names reach
the model from the datamodule (models never import data/, see tests/test_architecture.py).
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import hydra
import numpy as np
import pytest
import torch
from matplotlib.figure import Figure

from gala_exp.callbacks import ReconstructionFigure
from gala_exp.models.latent_action.figure import figure_rows, row_label
from gala_testing import compose_config

pytestmark = pytest.mark.usefixtures("one_thread")

EMBODIMENTS = ("emb_a", "emb_b", "emb_c")
SOURCES = ("src_x", "src_y")
N = 64


def synthetic_batch() -> dict:
    """Three samples of two sources; sample 0's left hand is absent in both frames (zero cloud, mask False)."""
    g = torch.Generator().manual_seed(0)
    B = 3
    mask = torch.ones(B, 2, 2, dtype=torch.bool)
    mask[0, :, 0] = False
    points = torch.randn(B, 2, 2, N, 3, generator=g) * torch.tensor([0.3, 1.0, 0.1]) + 0.5  # anisotropic
    points = torch.where(mask[..., None, None], points, torch.zeros(()))
    return {
        "image": torch.randint(0, 256, (B, 2, 1, 3, 48, 48), dtype=torch.uint8, generator=g),
        "image_mask": torch.ones(B, 1, dtype=torch.bool),
        "points": points, "points_mask": mask,
        "embodiment": torch.tensor([2, 0, 1]), "dataset": torch.tensor([1, 0, 0]),
        "episode": torch.tensor([7, 3, 4]), "frame": torch.tensor([12, 0, 5]),
        "task": torch.zeros(B, dtype=torch.long), "language": ["pick"] * B,
    }


@pytest.fixture(scope="module")
def gala(tmp_path_factory):
    cfg = compose_config(["model=gala", f"++data.num_points={N}", "++data.num_views=1", "model.transformer.depth=1"],
                         tmp_path=tmp_path_factory.mktemp("cfg"))
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.model).eval()


def hand_axes(subfig, side: str) -> list:
    return [ax for ax in subfig.axes if ax.get_title().startswith(f"{side} ·")]


def test_rows_name_source_and_embodiment_and_hands_share_one_equal_aspect_box(gala):
    batch = synthetic_batch()
    fig = gala.reconstruction_figure(batch, num_samples=2, embodiment_names=EMBODIMENTS, source_names=SOURCES)
    rows = fig.subfigs
    assert len(rows) == 2
    # one row per source first: sample 0 (src_y, emb_c), then sample 1 (src_x, emb_a)
    assert "source: src_y" in rows[0].get_suptitle() and "embodiment: emb_c" in rows[0].get_suptitle()
    assert "episode 7, frame 12" in rows[0].get_suptitle()
    assert "source: src_x" in rows[1].get_suptitle() and "embodiment: emb_a" in rows[1].get_suptitle()
    drawn = {0: ("right",), 1: ("left", "right")}
    for r, sides in drawn.items():
        for side in sides:
            axes = hand_axes(rows[r], side)
            assert [ax.get_title().split("\n")[0] for ax in axes] == \
                [f"{side} · start", f"{side} · goal", f"{side} · predicted goal"]
            limits = [(ax.get_xlim(), ax.get_ylim(), ax.get_zlim()) for ax in axes]
            assert all(np.allclose(lim, limits[0]) for lim in limits), limits  # shared between the three panels
            spans = [hi - lo for lo, hi in limits[0]]
            assert np.allclose(spans, spans[0]), spans  # a cube: equal aspect in data units ...
            for ax in axes:
                assert np.allclose(ax.get_box_aspect(), ax.get_box_aspect()[0])  # ... drawn in a cubic box
                (scatter,) = ax.collections  # one cloud per panel
                xs, ys, zs = scatter._offsets3d
                for values, (lo, hi) in zip((xs, ys, zs), limits[0]):
                    assert lo <= np.min(values) and np.max(values) <= hi  # nothing clipped
            assert "chamfer" in axes[2].get_title()


def test_an_invalid_hand_is_a_labelled_empty_panel_not_the_zero_cloud(gala):
    fig = gala.reconstruction_figure(synthetic_batch(), num_samples=2, embodiment_names=EMBODIMENTS,
                                     source_names=SOURCES)
    row = fig.subfigs[0]  # sample 0: left hand absent in both frames
    assert hand_axes(row, "left") == []
    (absent,) = [ax for ax in row.axes if ax.get_title() == "left hand: not present"]
    assert absent.name == "rectilinear" and not absent.collections and not absent.lines
    assert any("no valid start -> goal pair" in t.get_text() for t in absent.texts)
    # the whole figure: 3 panels per valid hand, 1 per absent one, and no point drawn at the zero cloud's origin
    assert len(fig.axes) == 1 + 3 + 3 + 3
    for ax in fig.axes:
        for coll in ax.collections:
            pts = np.stack(coll._offsets3d, axis=-1)
            assert not np.all(pts == 0, axis=-1).any()


def test_metis_draws_only_the_valid_keypoint_slots(tmp_path):
    """A gripper has 3 of the 11 keypoint slots: its panels show 3 points each (a dexterous hand all 11), and the
    empty slots' zeros are never drawn at the origin."""
    from gala_exp.embodiments.keypoints import NUM_KEYPOINT_SLOTS as K

    cfg = compose_config(["model=metis", "++data.num_views=1", "model.transformer.depth=1"], tmp_path=tmp_path)
    torch.manual_seed(0)
    metis = hydra.utils.instantiate(cfg.model).eval()
    batch = synthetic_batch()
    g = torch.Generator().manual_seed(1)
    slots = torch.ones(3, 2, 2, K, dtype=torch.bool)
    slots[1, :, 0, 3:] = False  # sample 1's left hand: a gripper, 3 valid slots
    slots = slots & batch["points_mask"][..., None]
    kp = torch.randn(3, 2, 2, K, 3, generator=g) + 2.0  # far from the origin
    kp = torch.where(slots[..., None], kp, torch.zeros(()))
    batch.update(keypoints=kp, keypoints_mask=batch["points_mask"], keypoints_slot_mask=slots,
                 keypoints_in_start=kp, keypoints_in_start_slot_mask=slots)
    fig = metis.reconstruction_figure(batch, num_samples=2, embodiment_names=EMBODIMENTS, source_names=SOURCES)
    counts = {}
    for r, row in enumerate(fig.subfigs):
        for side in ("left", "right"):
            for ax in hand_axes(row, side):
                (scatter,) = ax.collections
                pts = np.stack(scatter._offsets3d, axis=-1)
                assert not np.all(np.abs(pts) < 1e-6, axis=-1).any(), (r, side)  # no empty slot at the origin
                counts.setdefault((r, side), set()).add(len(pts))
    assert counts[(1, "left")] == {3} and counts[(1, "right")] == {K} and counts[(0, "right")] == {K}


def test_names_fall_back_to_ids_and_rows_prefer_distinct_sources():
    batch = synthetic_batch()
    assert row_label(batch, 0) == "source: dataset id 1 · embodiment: embodiment id 2 · episode 7, frame 12"
    assert row_label(batch, 1, embodiment_names=EMBODIMENTS, source_names=SOURCES[:0]).startswith(
        "source: dataset id 0 · embodiment: emb_a")
    assert figure_rows(batch, 2, 3) == [0, 1]
    assert figure_rows({"dataset": torch.tensor([0, 0, 0, 1])}, 2, 4) == [0, 3]
    assert figure_rows({"dataset": torch.tensor([0, 0, 0, 1])}, 3, 4) == [0, 3, 1]
    assert figure_rows({}, 5, 2) == [0, 1]


class _Recorder:
    """A module stub that records what the callback hands to `reconstruction_figure`."""

    def __init__(self) -> None:
        self.calls: list[dict] = []

    def reconstruction_figure(self, batch, **names):
        self.calls.append(names)
        fig = Figure(figsize=(2, 2))
        fig.add_subplot().set_title("row")
        return fig


def test_callback_names_the_ids_from_the_datamodule(tmp_path: Path):
    datamodule = SimpleNamespace(embodiment_names=list(EMBODIMENTS), source_names=SOURCES)
    trainer = SimpleNamespace(datamodule=datamodule, is_global_zero=True, sanity_checking=False, global_step=10,
                              loggers=[])
    module = _Recorder()
    callback = ReconstructionFigure(tmp_path)
    callback.on_validation_batch_end(trainer, module, None, synthetic_batch(), 0)
    callback.on_validation_epoch_end(trainer, module)
    assert module.calls == [{"embodiment_names": EMBODIMENTS, "source_names": SOURCES}]
    assert (tmp_path / "recon.png").stat().st_size > 0 and (tmp_path / "recon" / "step0000010.png").exists()
    # names given to the callback win; no datamodule: the ids are shown (names None)
    callback = ReconstructionFigure(tmp_path, source_names=["given"])
    assert callback.names(trainer) == {"embodiment_names": EMBODIMENTS, "source_names": ("given",)}
    assert ReconstructionFigure(tmp_path).names(SimpleNamespace(datamodule=None)) == \
        {"embodiment_names": None, "source_names": None}
