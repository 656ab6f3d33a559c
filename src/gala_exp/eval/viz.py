"""Pictures people would rather look at than read: embodiment point clouds, reconstructions, contact sheets.

Everything here renders with matplotlib's Agg backend (no display needed) and writes PNG files. The
``show_embodiments`` task (:mod:`gala_exp.tasks.show_embodiments`) draws with :func:`embodiment_clouds` and
:func:`plot_rows`.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from gala_exp.batch import SIDES

log = logging.getLogger(__name__)

# Canonical-frame axes (docs/design.md §3): fingers +y, thumb side +x, palm +z (right) / -z (left).
_VIEW = dict(elev=25.0, azim=-65.0)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def scatter_cloud(ax, points: np.ndarray, *, color=None, title: str | None = None, size: float = 2.0,
                  center: np.ndarray | None = None, half: float | None = None) -> None:
    """Draw one cloud `points: (N, 3)` on a 3-D axis with equal aspect, coloured along +y (the finger axis).

    `center`/`half` fix the box (a cube of half-width `half`), so clouds of one row share a scale.
    """
    pts = np.asarray(points, dtype=np.float32)
    c = color if color is not None else pts[:, 1]
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], s=size, c=c, cmap=None if color is not None else "viridis",
               depthshade=False, linewidths=0)
    lo, hi = pts.min(0), pts.max(0)
    center = (lo + hi) / 2 if center is None else center
    half = float((hi - lo).max() / 2 * 1.1 or 1.0) if half is None else half
    for setter, c0 in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), center):
        setter(c0 - half, c0 + half)
    ax.set_box_aspect((1, 1, 1))
    ax.view_init(**_VIEW)
    ax.set_xticklabels([]), ax.set_yticklabels([]), ax.set_zticklabels([])
    ax.set_xlabel("x", labelpad=-14, fontsize=7), ax.set_ylabel("y", labelpad=-14, fontsize=7)
    ax.set_zlabel("z", labelpad=-14, fontsize=7)
    if title:
        ax.set_title(title, fontsize=7, pad=0)


def _interp_configs(limits: torch.Tensor, num: int) -> tuple[torch.Tensor, np.ndarray]:
    """`num` joint configurations from the lower to the upper limit of every joint: (num, J) and the fractions."""
    alphas = np.linspace(0.0, 1.0, num)
    lo, hi = limits[:, 0], limits[:, 1]
    q = torch.stack([lo + float(a) * (hi - lo) for a in alphas])
    return q, alphas


def embodiment_clouds(names: Sequence[str] | None = None, *, num_configs: int = 4, num_points: int = 1024,
                      seed: int = 42, progress: bool = True):
    """Canonical-frame clouds of every embodiment at `num_configs` joint configurations.

    Returns (rows, skipped): rows is a list of (label, [(caption, cloud (N,3) np.float32), ...]); skipped lists
    (name, reason) for embodiments that cannot be built on this machine (e.g. xhand without its URDF).
    Robots sweep every joint from its lower to its upper limit; the human hand goes from open to fist through the
    procedural hand's named poses, sampled from its mesh exactly as a reconstructor's MANO mesh would be.
    """
    from rich.progress import track

    from gala_exp import embodiments

    names = list(names) if names else embodiments.names()
    rows, skipped = [], []
    gen = torch.Generator().manual_seed(seed)
    for name in track(names, description="embodiment clouds", disable=not progress):
        emb = embodiments.get(name)
        try:
            if emb.kind == "human":
                rows.extend(_human_rows(emb, num_configs, num_points, gen))
                continue
            ees = emb.end_effectors
        except (FileNotFoundError, ImportError) as exc:
            skipped.append((name, str(exc).splitlines()[0]))
            log.warning("skipping %s: %s", name, exc)
            continue
        for side, ee in ees.items():
            ee = ee.with_bank(num_points)  # num_points per cloud, resampled from a bank of 4x that (App. A-b)
            q, alphas = _interp_configs(ee.joint_limits, num_configs)
            with torch.no_grad():
                cloud = ee.point_cloud(q, generator=gen)
                rot = emb.canonical_rotation[side].to(cloud)
                cloud = cloud @ rot.T
            rows.append((f"{name} ({side})", [(f"q = lo + {a:.2f}(hi-lo)", c.numpy()) for a, c in zip(alphas, cloud)]))
    return rows, skipped


def _human_rows(emb, num_configs: int, num_points: int, gen: torch.Generator):
    from gala_exp.embodiments.procedural_hand import ProceduralHand

    rows = []
    for side in SIDES:
        hand = ProceduralHand(side=side)
        open_q, fist_q = np.asarray(hand.pose("open")), np.asarray(hand.pose("fist"))
        alphas = np.linspace(0.0, 1.0, num_configs)
        qs = np.stack([open_q + a * (fist_q - open_q) for a in alphas]).astype(np.float32)
        verts, faces = hand.mesh(qs)
        kps = hand.keypoints(qs)
        cloud, valid = emb.point_cloud_from_mesh(torch.as_tensor(np.asarray(verts), dtype=torch.float32),
                                                 torch.as_tensor(np.asarray(faces), dtype=torch.long),
                                                 torch.as_tensor(np.asarray(kps), dtype=torch.float32),
                                                 n=num_points, generator=gen)
        rows.append((f"human_hand ({side})",
                     [(f"open->fist {a:.2f}", c.numpy()) for a, c in zip(alphas, cloud)]))
    return rows


def plot_rows(rows, out: str | Path, *, title: str | None = None, skipped=()) -> Path:
    """A grid figure: one row per (embodiment, side), one column per configuration. Returns the PNG path."""
    plt = _plt()
    ncols = max(len(cells) for _, cells in rows)
    fig = plt.figure(figsize=(2.1 * ncols + 1.2, 2.1 * len(rows) + 0.6), dpi=110)
    for r, (label, cells) in enumerate(rows):
        allpts = np.concatenate([c for _, c in cells])
        lo, hi = allpts.min(0), allpts.max(0)
        center, half = (lo + hi) / 2, float((hi - lo).max() / 2 * 1.05 or 1.0)
        for c, (caption, cloud) in enumerate(cells):
            ax = fig.add_subplot(len(rows), ncols, r * ncols + c + 1, projection="3d")
            scatter_cloud(ax, cloud, title=caption, center=center, half=half)
            if c == 0:
                ax.text2D(-0.25, 0.5, label, transform=ax.transAxes, rotation=90, va="center", ha="center",
                          fontsize=8, fontweight="bold")
    note = title or "canonical frame: fingers +y, thumb side +x, palm +z (right) / -z (left); metres"
    if skipped:
        import textwrap

        why = "; ".join(f"{n}: {reason}" for n, reason in skipped)
        note += "\n" + "\n".join(textwrap.wrap("not drawn — " + why, width=110))
    fig.suptitle(note, fontsize=8)
    fig.tight_layout(rect=(0.02, 0, 1, 0.97))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
