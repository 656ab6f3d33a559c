"""The `show_embodiments` task: a PNG of every registered embodiment's canonical point cloud at a few joint
configurations (and the human hand's), drawn by :mod:`gala_exp.eval.viz`.

``python run.py experiment=show_embodiments`` (settings: ``conf/task/show_embodiments.yaml``).
"""

from __future__ import annotations

import logging

from gala_exp.eval.viz import embodiment_clouds, plot_rows

log = logging.getLogger(__name__)

__all__ = ["show_embodiments"]


def show_embodiments(cfg, *, names=None, num_configs: int = 4, num_points: int = 1024, seed: int = 42,
                     out: str = "embodiments.png") -> dict:
    """Write the picture to ``out``; returns the figure path, row count, skipped embodiments and cloud size."""
    rows, skipped = embodiment_clouds(names, num_configs=num_configs, num_points=num_points, seed=seed)
    path = plot_rows(rows, out, skipped=skipped)
    log.info("wrote %s (%d rows, %d skipped)", path, len(rows), len(skipped))
    print(f"wrote {path}")
    return {"figure": str(path), "rows": len(rows), "skipped": [n for n, _ in skipped],
            "points_per_cloud": int(num_points)}
