"""The stage-1 reconstruction picture (``recon.png``): one row per sample, per hand its start, goal and prediction.

::

    ┌ #0  source: human · embodiment: human_hand · episode 3, frame 12 ─────────────────────────────────┐
    │ left · start │ left · goal │ left · predicted goal ║ right hand: not present (no valid pair)      │
    └──────────────┴─────────────┴───────────────────────╨──────────────────────────────────────────────┘

The three panels of a hand share one box: the same limits on every axis (a cube around the union of the three
clouds, so equal aspect) or, for joint vectors, the same x and y limits, so a reader compares shapes and positions
directly. A hand without a valid start -> goal pair (``valid`` false: ``points_mask`` / ``keypoints_mask`` /
``native_mask`` false in a frame) is one labelled empty panel: the all-zero cloud that stands in for it in the batch
is not data and is never drawn; likewise an absent start of a pair whose goal is drawn (OPFA reconstructs each
frame alone) is a "start: not present" panel, and a keypoint cloud shows its valid slots only (a gripper's 3 of 11:
METIS's empty slots are zeros in the batch, not points at the origin). Each row names the sample's source (the batch's
``dataset`` id) and embodiment (its ``embodiment`` id) through the vocabularies the caller passes: the model knows ids,
the data config knows names (``GalaDataModule.source_names`` / ``embodiment_names``;
:class:`gala_exp.callbacks.ReconstructionFigure` hands them over), and a name the caller did not give shows as its
id.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from torch import Tensor

from gala_exp.batch import SIDES
from gala_exp.models.latent_action.geometry_variants import FigureData

__all__ = ["MAX_POINTS", "draw_reconstruction", "figure_rows", "row_label"]

#: At most this many points per drawn cloud (every k-th point): more only darkens the panel.
MAX_POINTS = 512
# Canonical hand frame (docs/design.md §3): fingers +y, thumb side +x, palm +z (right) / -z (left); the same view as
# gala_exp.eval.viz's embodiment pictures.
_VIEW = {"elev": 25.0, "azim": -65.0}
_STYLE = {"start": "0.45", "goal": "tab:blue", "pred": "tab:red"}


def figure_rows(batch: Mapping[str, Any], num_rows: int, batch_size: int) -> list[int]:
    """Which samples of ``batch`` to draw: up to ``num_rows`` indices, one per source (``dataset`` id) first, in
    batch order, then the next samples in batch order, so the rows show as many sources as the batch holds."""
    n = max(1, min(num_rows, batch_size))
    ids = batch.get("dataset")
    if not isinstance(ids, Tensor) or ids.ndim != 1 or ids.shape[0] != batch_size:
        return list(range(n))
    first: dict[int, int] = {}  # dataset id -> its first sample
    for i, d in enumerate(ids.tolist()):
        first.setdefault(d, i)
    chosen = list(first.values())[:n]
    return chosen + [i for i in range(batch_size) if i not in chosen][: n - len(chosen)]


def _name(vocabulary: Sequence[str] | None, index: int, kind: str) -> str:
    if vocabulary is not None and 0 <= index < len(vocabulary):
        return str(vocabulary[index])
    return f"{kind} id {index}"


def row_label(batch: Mapping[str, Any], i: int, *, embodiment_names: Sequence[str] | None = None,
              source_names: Sequence[str] | None = None) -> str:
    """``"source: <name> · embodiment: <name> · episode e, frame t"`` of sample ``i`` (parts the batch lacks are
    left out; an id outside the vocabulary shows as ``"<kind> id <n>"``)."""

    def item(key: str) -> int | None:
        v = batch.get(key)
        return int(v[i]) if isinstance(v, Tensor) and v.ndim == 1 and v.shape[0] > i else None

    parts = []
    if (d := item("dataset")) is not None:
        parts.append(f"source: {_name(source_names, d, 'dataset')}")
    if (e := item("embodiment")) is not None:
        parts.append(f"embodiment: {_name(embodiment_names, e, 'embodiment')}")
    if (ep := item("episode")) is not None:
        parts.append(f"episode {ep}" + (f", frame {t}" if (t := item("frame")) is not None else ""))
    return " · ".join(parts) or "source and embodiment unknown (the batch has no ids)"


def _cube(clouds: Sequence[np.ndarray]) -> tuple[np.ndarray, float]:
    """Centre (3,) and half-width of the cube holding every point of ``clouds`` (each (N, 3)), 5% margin."""
    pts = np.concatenate(clouds)
    lo, hi = pts.min(0), pts.max(0)
    return (lo + hi) / 2, float((hi - lo).max() / 2 * 1.05) or 1.0


def _draw_points(ax, cloud: np.ndarray, colour: str, center: np.ndarray, half: float) -> None:
    size = 8.0 if len(cloud) <= 32 else 2.5  # keypoints (11 slots) must stay visible
    ax.scatter(cloud[:, 0], cloud[:, 1], cloud[:, 2], s=size, c=colour, depthshade=False, linewidths=0)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        setter(c - half, c + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(**_VIEW)
    ax.tick_params(labelsize=5, pad=0)
    for axis in ("x", "y", "z"):
        ax.locator_params(axis=axis, nbins=3)
    ax.set_xlabel("x", fontsize=6, labelpad=-8), ax.set_ylabel("y", fontsize=6, labelpad=-8)
    ax.set_zlabel("z", fontsize=6, labelpad=-8)


def _absent(ax, what: str, why: str) -> None:
    """An empty panel titled ``"<what>: not present"`` that says ``why``: nothing is plotted in it."""
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_facecolor("0.96")
    for spine in ax.spines.values():
        spine.set_color("0.8")
    ax.set_title(f"{what}: not present", fontsize=8)
    ax.text(0.5, 0.5, why, transform=ax.transAxes, ha="center", va="center", fontsize=7, color="0.35")


_NO_PAIR = ("no valid start -> goal pair (the hand's mask is false in a frame):\n"
            "the zeros that stand in for it in the batch are not drawn")
_NO_START = "absent in the start frame:\nits zeros are not drawn"


def draw_reconstruction(data: FigureData, *, plot: str, metric: str | None, rows: Sequence[str],
                        note: str | None = None):
    """A matplotlib Figure of ``data`` (M samples): a row per sample titled ``rows[i]``, per hand (``SIDES``) the
    panels start | goal | ``data.label`` sharing their limits, or one "not present" panel where ``data.valid`` is
    false.

    ``data.source`` / ``target`` / ``pred``: (M, H, N, 3) clouds (``plot="points"``) or (M, H, J) vectors
    (``plot="vector"``); ``error`` (M, H) is printed over the prediction as ``metric``; ``valid`` (M, H) bool;
    where ``source_valid`` (M, H) is false the start panel alone is "not present" and the box holds goal and
    prediction. ``note`` (default: the frame and units) is the figure's suptitle.
    """
    from matplotlib.figure import Figure

    src, tgt, pred = (x.detach().float().cpu().numpy() for x in (data.source, data.target, data.pred))
    valid = data.valid.detach().cpu().bool().numpy()
    src_valid = valid if data.source_valid is None else data.source_valid.detach().cpu().bool().numpy() & valid
    err = data.error.detach().float().cpu().numpy()
    M, H = src.shape[:2]
    everywhere = np.ones(src.shape[:3], dtype=bool)
    src_pts, tgt_pts = (everywhere if m is None else m.detach().cpu().bool().numpy()
                        for m in (data.source_points, data.target_points))
    if len(rows) != M:
        raise ValueError(f"draw_reconstruction: {len(rows)} row labels for {M} samples")
    if plot not in ("points", "vector"):
        raise ValueError(f"draw_reconstruction: plot must be 'points' or 'vector', got {plot!r}")
    fig = Figure(figsize=(2.3 * 3 * H, 2.5 * M + 0.4), layout="constrained")
    subfigs = np.atleast_1d(fig.subfigures(M, 1))
    step = max(1, src.shape[2] // MAX_POINTS) if plot == "points" else 1
    for i, sub in enumerate(subfigs):
        sub.suptitle(f"#{i}  {rows[i]}", fontsize=9, fontweight="bold", ha="left", x=0.01)
        grid = sub.add_gridspec(1, 3 * H)
        for h in range(H):
            side = SIDES[h]
            if not valid[i, h]:
                _absent(sub.add_subplot(grid[0, 3 * h: 3 * h + 3]), f"{side} hand", _NO_PAIR)
                continue
            # (style, values, caption, is data): an absent start (OPFA's goal-only pairs) is not data either
            if plot == "points":  # only the points that are data (METIS's empty keypoint slots are not)
                s_i, t_i = src[i, h][src_pts[i, h]], tgt[i, h][tgt_pts[i, h]]
                p_i = pred[i, h][tgt_pts[i, h]]
            else:
                s_i, t_i, p_i = src[i, h], tgt[i, h], pred[i, h]
            panels = [("start", s_i, "start", bool(src_valid[i, h]) and len(s_i) > 0),
                      ("goal", t_i, "goal", True), ("pred", p_i, data.label, True)]
            drawn = [values for _, values, _, present in panels if present]
            if plot == "points":
                center, half = _cube([values[::step] for values in drawn])
            else:
                lo, hi = float(np.min(drawn)), float(np.max(drawn))
                pad = 0.05 * (hi - lo) or 1.0
            for k, (style, values_k, caption, present) in enumerate(panels):
                if not present:
                    _absent(sub.add_subplot(grid[0, 3 * h + k]), f"{side} start", _NO_START)
                    continue
                title = f"{side} · {caption}"
                if style == "pred" and metric is not None:
                    title += f"\n{metric} {float(err[i, h]):.4g}"
                if plot == "points":
                    ax = sub.add_subplot(grid[0, 3 * h + k], projection="3d")
                    _draw_points(ax, values_k[::step], _STYLE[style], center, half)
                else:
                    ax = sub.add_subplot(grid[0, 3 * h + k])
                    ax.plot(values_k, color=_STYLE[style], marker=".", lw=1)
                    ax.set_xlim(-0.5, len(values_k) - 0.5), ax.set_ylim(lo - pad, hi + pad)
                    ax.set_xlabel("joint", fontsize=6), ax.tick_params(labelsize=5)
                ax.set_title(title, fontsize=8, color=_STYLE[style] if style != "start" else "black")
    if note is None:
        note = ("canonical hand frame (fingers +y, thumb side +x), batch units (metres x point_scale); "
                "a hand's three panels share one equal-aspect box" if plot == "points" else
                "per-hand joint vectors (padded slots included); a hand's three panels share their axes")
    fig.suptitle(note, fontsize=8)
    return fig
