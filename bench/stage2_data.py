"""Stage-2 training throughput with the real datamodule (the embedded demonstrations, data=sim_demos): samples/s of
the whole training step — DataLoader worker, on-device batch (the GR-1 transform, the stage-1 view and its clouds,
the frozen tokenizer's codes), the tiny VLA's forward and backward, AdamW — for the recipes side by side, in one run:

    python bench/stage2_data.py [--steps 40] [--threads 2]

1. experiment=stage2: 224-px frames, frozen random vision tower, codes computed for every batch;
2. experiment=stage2_screen (112-px frames, trained vision tower) with the codes computed for every batch;
3. the same with every pair's codes already in the code cache: the stage-1 view is not built at all.

Needs the demonstrations (python run.py experiment=make_sim_demos). Prints a table with the load average and writes
bench/results/stage2_data.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))  # bench/stage1.py: compose
os.environ.setdefault("GALA_ROOT", str(REPO))
RESULTS = REPO / "bench" / "results" / "stage2_data.json"

RECIPES = {
    "experiment=stage2: 224 px, frozen vision": ["experiment=stage2"],
    "experiment=stage2_screen: 112 px, trained vision": ["experiment=stage2_screen"],
}


def build(overrides, tmp: Path, cache: Path | None):
    import hydra

    from stage1 import compose

    ov = [f"paths.work_dir={tmp}", f"paths.output_dir={tmp / 'out'}",
          f"paths.data_dir={REPO / 'data'}", "data.num_workers=1", *overrides]
    ov.append(f"model.code_cache={cache if cache is not None else 'null'}")
    cfg = compose(ov)
    dm = hydra.utils.instantiate(cfg.data)
    dm.setup()
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    module.model.metadata = dm.stage2_metadata()
    if module.code_cache is not None:
        dm.code_lookup = module.code_cache.lookup
    return dm, module


def timed_steps(dm, module, steps: int, warm: int = 3) -> float:
    opt = torch.optim.AdamW(module.param_groups(), lr=1e-4)
    module.train()
    it = iter(dm.train_dataloader())
    t = None
    for i in range(warm + steps):
        if i == warm:
            t = time.perf_counter()
        b = dm.make_geometry(next(it), train=True)
        opt.zero_grad(set_to_none=True)
        module.losses(b)["loss"].backward()
        opt.step()
    return (time.perf_counter() - t) / steps


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    load = os.getloadavg()[0]
    out: dict = {"threads": args.threads, "steps": args.steps}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows = []
        for i, (name, ov) in enumerate(RECIPES.items()):
            dm, module = build(ov, tmp / f"recipe{i}", None)
            s = timed_steps(dm, module, args.steps)
            rows.append((name + ", codes computed", s, dm.batch_size))
        # the cached path: fill the cache with the pairs the timed steps will draw, then time the same draws
        dm, module = build(RECIPES["experiment=stage2_screen: 112 px, trained vision"], tmp / "cached",
                           tmp / "codes")
        timed_steps(dm, module, args.steps + 3, warm=0)  # computes and caches the codes of this loader order
        s = timed_steps(dm, module, args.steps)  # the same loader order: every pair cached
        assert module.code_cache.hits > 0
        rows.append(("experiment=stage2_screen, codes cached (no stage-1 view)", s, dm.batch_size))
    base = rows[0][1]
    print(f"{'recipe':<66} {'s/step':>8} {'samples/s':>10} {'vs earlier':>10}")
    for name, s, bs in rows:
        print(f"{name:<66} {s:8.3f} {bs / s:10.1f} {base / s:9.2f}x")
        out[name] = {"s_per_step": s, "samples_per_s": bs / s, "speedup_vs_earlier": base / s}
    out["loadavg_before_after"] = [load, os.getloadavg()[0]]
    print(f"load average (1 min) before/after: {load:.2f} / {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
