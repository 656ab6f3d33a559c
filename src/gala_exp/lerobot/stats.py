"""Dataset statistics in lerobot's layout: per feature min / max / mean / std / count and the quantiles q01..q99,
per episode (`compute_episode_stats`) and combined over episodes as lerobot combines them (`aggregate_stats`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = ["QUANTILES", "STAT_NAMES", "aggregate_stats", "compute_episode_stats", "stats_to_json"]

STAT_NAMES = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}


def _image_sample_indices(n: int) -> np.ndarray:
    # As lerobot: every frame for short episodes, else ~n**0.75 evenly spaced frames (between 100 and 10000).
    if n <= 100:
        return np.arange(n)
    k = int(min(max(100, n**0.75), 10000))
    return np.round(np.linspace(0, n - 1, k)).astype(np.int64)


def _uint8_channel_stats(img: np.ndarray) -> dict[str, np.ndarray]:
    """min / max / mean / std and the quantiles of each channel of uint8 pixels (..., 3), as values / 255, from
    each channel's 256-bin histogram: what the float64 reductions and ``np.quantile(..., method="linear")`` give
    on ``img / 255`` (the same order statistics, numpy's interpolation formula), without the (N, 3) float64 copy
    and its partitions (a 3.2x faster HOI4D episode)."""
    levels = np.arange(256, dtype=np.float64) / 255.0
    out: dict[str, list] = {k: [] for k in ("min", "max", "mean", "std", *QUANTILES)}
    for c in range(img.shape[-1]):
        counts = np.bincount(np.ascontiguousarray(img[..., c]).reshape(-1), minlength=256)
        n = int(counts.sum())
        present = np.flatnonzero(counts)
        out["min"].append(levels[present[0]])
        out["max"].append(levels[present[-1]])
        mean = float((counts * levels).sum() / n)
        out["mean"].append(mean)
        out["std"].append(float(np.sqrt((counts * (levels - mean) ** 2).sum() / n)))
        ends = np.cumsum(counts)  # sorted position i holds the first level whose cumulative count exceeds i
        for q, p in QUANTILES.items():
            h = p * (n - 1)
            i = int(np.floor(h))
            t = h - i
            a = levels[np.searchsorted(ends, i, side="right")]
            b = levels[np.searchsorted(ends, min(i + 1, n - 1), side="right")]
            d = b - a  # numpy's _lerp: a + d t, or b - d (1 - t) from t >= 0.5
            out[q].append(b - d * (1 - t) if t >= 0.5 else a + d * t)
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def compute_episode_stats(frames: Mapping[str, np.ndarray], features: Mapping[str, dict]) -> dict[str, dict]:
    """Per-feature statistics of one episode.

    frames: {feature: (T, ...) array}; video features as uint8 (T, H, W, 3). Numeric features reduce over time:
    min/max keep the feature's kind (ints stay ints), mean/std (population std) and quantiles are float64,
    count = [T]. Images: per channel over sampled frames and pixels, values in [0, 1], shape (3, 1, 1), as
    lerobot stores them. Quantiles are numpy's exact (linear) ones; lerobot's histogram estimates differ slightly.
    """
    out = {}
    for k, x in frames.items():
        dtype = features[k]["dtype"]
        x = np.asarray(x)
        if dtype in ("video", "image"):
            idx = _image_sample_indices(len(x))
            img = x[idx]
            stride = max(1, max(img.shape[1:3]) // 150) if max(img.shape[1:3]) > 300 else 1
            img = img[:, ::stride, ::stride]
            if img.dtype == np.uint8:
                s = _uint8_channel_stats(img)
            else:
                v = img.reshape(-1, 3).astype(np.float64) / 255.0  # (N*H*W, 3)
                s = {"min": v.min(0), "max": v.max(0), "mean": v.mean(0), "std": v.std(0)}
                s.update({q: np.quantile(v, p, axis=0) for q, p in QUANTILES.items()})
            s = {n: a.reshape(3, 1, 1) for n, a in s.items()}
            s["count"] = np.array([len(x)])
        else:
            v = x.reshape(len(x), -1)
            is_int = v.dtype.kind in "iub"
            vf = v.astype(np.float64)
            s = {"min": v.min(0).astype(np.int64) if is_int else vf.min(0),
                 "max": v.max(0).astype(np.int64) if is_int else vf.max(0),
                 "mean": vf.mean(0), "std": vf.std(0), "count": np.array([len(x)])}
            s.update({q: np.quantile(vf, p, axis=0) for q, p in QUANTILES.items()})
        out[k] = {n: s[n] for n in STAT_NAMES}
    return out


def aggregate_stats(per_episode: Sequence[Mapping[str, Mapping[str, np.ndarray]]]) -> dict[str, dict]:
    """Combine episode statistics as lerobot does: min of mins, max of maxes, count-weighted mean, pooled
    (population) variance, summed counts; quantiles are count-weighted means of the episode quantiles."""
    keys = list(dict.fromkeys(k for ep in per_episode for k in ep))
    out = {}
    for k in keys:
        eps = [ep[k] for ep in per_episode if k in ep]
        counts = np.array([float(np.asarray(e["count"]).reshape(-1)[0]) for e in eps])
        w = counts / counts.sum()
        shape = (-1,) + (1,) * (np.asarray(eps[0]["mean"]).ndim)
        wb = w.reshape(shape)
        means = np.stack([np.asarray(e["mean"], dtype=np.float64) for e in eps])
        mean = (wb * means).sum(0)
        var = (wb * (np.stack([np.asarray(e["std"], dtype=np.float64) for e in eps]) ** 2
                     + (means - mean) ** 2)).sum(0)
        s = {"min": np.min(np.stack([np.asarray(e["min"]) for e in eps]), 0),
             "max": np.max(np.stack([np.asarray(e["max"]) for e in eps]), 0),
             "mean": mean, "std": np.sqrt(var), "count": np.array([int(counts.sum())])}
        for q in QUANTILES:
            if all(q in e for e in eps):
                s[q] = (wb * np.stack([np.asarray(e[q], dtype=np.float64) for e in eps])).sum(0)
        out[k] = s
    return out


def stats_to_json(stats: Mapping[str, Mapping[str, np.ndarray]]) -> dict:
    """{feature: {stat: ndarray}} -> the same with nested lists, as stats.json stores it."""
    return {k: {s: np.asarray(v).tolist() for s, v in d.items()} for k, d in stats.items()}
