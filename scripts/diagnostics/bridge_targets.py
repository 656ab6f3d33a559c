"""How learnable are the bridge's targets? (docs/results.md §5.1)::

    python scripts/diagnostics/bridge_targets.py <stage-2 run dir> [--experiment stage2_dart400_sim] [--batches 8]

From the run's code cache (``<run>/code_cache/*.pt``, every training pair's codes as the run computed them):
1. *task and phase*: each token position's code of the held-out half of every source's episodes predicted by the
   majority code of the other half's pairs in the same fortieth of the episode, against the per-source majority;
2. *smoothness*: how often a pair's code equals the code of the pair two start frames later in its episode.
Then, recomputed with the experiment's tokenizer on ``--batches`` batches of consecutive training pairs, for the
robot clouds resampled every frame (``data.bank_oversample=4``, the recipe) and for a fixed per-link sample
(``data.bank_oversample=1``):
3. the agreement of two resampling draws of the same pair, and of consecutive pairs of an episode.
Streams: GALA's visual tokens 0-3 and geometric tokens 4-7 (the bridge spec's order).
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "bench"))  # bench/stage1.py: compose
os.environ.setdefault("GALA_ROOT", str(REPO))
STREAMS = {"visual": slice(0, 4), "geometric": slice(4, 8)}


def phase_predictability(keys: np.ndarray, codes: np.ndarray, bins: int = 40) -> tuple[float, float]:
    """(accuracy of the per-(source, phase bin) majority, accuracy of the per-source majority) on held-out episodes."""
    ds, ep, fr = keys.T
    hit = hit_maj = tot = 0
    for s in np.unique(ds):
        m = ds == s
        eps = np.unique(ep[m])
        test = set(np.random.default_rng(int(s)).choice(eps, len(eps) // 2, replace=False).tolist())
        length = {e: fr[m & (ep == e)].max() + 1 for e in eps}
        phase = np.array([f / length[e] for e, f in zip(ep[m], fr[m])])
        b = np.minimum((phase * bins).astype(int), bins - 1)
        held = np.array([e in test for e in ep[m]])
        for j in range(codes.shape[1]):
            c = codes[m][:, j]
            valid = c >= 0
            trn, tst = valid & ~held, valid & held
            maj = np.bincount(c[trn]).argmax()
            hit_maj += int((c[tst] == maj).sum())
            for k in range(bins):
                sel = trn & (b == k)
                pred = np.bincount(c[sel]).argmax() if sel.any() else maj
                hit += int((c[tst & (b == k)] == pred).sum())
            tot += int(tst.sum())
    return hit / tot, hit_maj / tot


def smoothness(keys: np.ndarray, codes: np.ndarray, gap: int = 2) -> dict[str, float]:
    index = {tuple(k): i for i, k in enumerate(keys.tolist())}
    pairs = np.array([(i, index[(a, b, c + gap)]) for i, (a, b, c) in enumerate(keys.tolist())
                      if (a, b, c + gap) in index])
    out = {}
    for name, sl in STREAMS.items():
        x, y = codes[pairs[:, 0], sl], codes[pairs[:, 1], sl]
        v = (x >= 0) & (y >= 0)
        out[name] = float(((x == y) & v).sum() / v.sum())
    return out


def recomputed(experiment: str, bank: int, batches: int) -> dict[str, tuple[float, float]]:
    import hydra
    from stage1 import compose

    tmp = Path(tempfile.mkdtemp())
    cfg = compose([f"paths.work_dir={tmp}", f"paths.output_dir={tmp / 'out'}", f"paths.data_dir={REPO / 'data'}",
                   f"experiment={experiment}", "model.code_cache=null", "data.num_workers=0",
                   f"data.bank_oversample={bank}"])
    dm = hydra.utils.instantiate(cfg.data)
    dm.setup()
    targets = hydra.utils.instantiate(cfg.model).bridge_targets
    it = iter(dm.pair_dataloader("train"))  # id order: consecutive pairs of one episode
    counts = {n: np.zeros(4, dtype=np.int64) for n in STREAMS}  # draws same, draws valid, next same, next valid
    with torch.no_grad():
        for _ in range(batches):
            raw = next(it)
            a = targets(dm.make_geometry(raw, train=True)["stage1"])
            b = targets(dm.make_geometry(raw, train=True)["stage1"])
            same_ep = (raw["dataset"][1:] == raw["dataset"][:-1]) & (raw["episode"][1:] == raw["episode"][:-1])
            for n, sl in STREAMS.items():
                v = (a[:, sl] >= 0) & (b[:, sl] >= 0)
                x, y = a[:-1, sl][same_ep], a[1:, sl][same_ep]
                w = (x >= 0) & (y >= 0)
                counts[n] += [int(((a[:, sl] == b[:, sl]) & v).sum()), int(v.sum()), int(((x == y) & w).sum()),
                              int(w.sum())]
    return {n: (c[0] / c[1], c[2] / c[3]) for n, c in counts.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--experiment", default="stage2_dart400_sim")
    ap.add_argument("--batches", type=int, default=8)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    (cache,) = sorted((args.run / "code_cache").glob("*.pt"))
    d = torch.load(cache, weights_only=False)
    keys, codes = d["keys"].numpy(), d["codes"].numpy()
    acc, maj = phase_predictability(keys, codes)
    print(f"{cache}: {len(keys)} pairs")
    print(f"task + phase (1/40 of the episode) majority {acc:.3f}  vs  per-task majority {maj:.3f}")
    for n, v in smoothness(keys, codes).items():
        print(f"{n:9s}: same code as the pair two frames later {v:.3f}")
    for bank in (4, 1):
        for n, (draws, nxt) in recomputed(args.experiment, bank, args.batches).items():
            print(f"bank_oversample={bank} {n:9s}: two draws of a pair agree {draws:.3f}; consecutive pairs {nxt:.3f}")


if __name__ == "__main__":
    main()
