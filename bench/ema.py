"""The cost of one weight-averaging update on the stage-2 recipe's VLA (`callbacks.ema`), per training step.

    python bench/ema.py [--threads 2] [--updates 50]

Both paths are torch's ``AveragedModel.update_parameters`` over the same module (the tiny VLA of
``experiment=stage2_dart400_sim_bank1_ema``, 5.8M weights, its buffers too): ``avg_fn=get_ema_avg_fn`` — one
``decay * e + (1 - decay) * w`` per tensor, what Lightning's ``EMAWeightAveraging`` does — against
``multi_avg_fn=get_ema_multi_avg_fn`` — one ``torch._foreach_lerp_`` over all of them, what the recipe uses. The
two averages agree to float rounding (printed). Writes bench/results/ema.json.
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
RESULTS = REPO / "bench" / "results" / "ema.json"


def vla() -> torch.nn.Module:
    import hydra

    sys.path.insert(0, str(REPO / "bench"))  # bench/stage1.py: compose
    from stage1 import compose

    tmp = Path(tempfile.mkdtemp())
    cfg = compose(["experiment=stage2_dart400_sim_bank1_ema", f"paths.output_dir={tmp}", f"paths.work_dir={tmp}"])
    torch.manual_seed(0)
    return hydra.utils.instantiate(cfg.model)


def time_updates(model: torch.nn.Module, n: int, **kw) -> tuple[float, torch.nn.Module]:
    from torch.optim.swa_utils import AveragedModel

    avg = AveragedModel(model, use_buffers=True, **kw)
    avg.update_parameters(model)  # the first update copies
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        steps = [{k: torch.randn(p.shape, generator=gen) * 1e-3 for k, p in model.named_parameters()} for _ in range(3)]
    total = 0.0
    for i in range(n):
        with torch.no_grad():
            for k, p in model.named_parameters():
                p.add_(steps[i % 3][k])
        t0 = time.perf_counter()
        avg.update_parameters(model)
        total += time.perf_counter() - t0
    return total / n, avg


def main() -> None:
    from torch.optim.swa_utils import get_ema_avg_fn, get_ema_multi_avg_fn

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--updates", type=int, default=50)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    load = os.getloadavg()[0]
    base = vla()
    state = {k: v.clone() for k, v in base.state_dict().items()}
    res = {"threads": args.threads, "updates": args.updates,
           "weights": sum(p.numel() for p in base.parameters())}
    res["per_tensor_s"], a = time_updates(base, args.updates, avg_fn=get_ema_avg_fn(0.999))
    base.load_state_dict(state)
    res["foreach_s"], b = time_updates(base, args.updates, multi_avg_fn=get_ema_multi_avg_fn(0.999))
    res["max_abs_difference"] = max((pa - pb).abs().max().item()
                                    for pa, pb in zip(a.module.parameters(), b.module.parameters()) if pa.numel())
    res["loadavg_1min_before_after"] = [load, os.getloadavg()[0]]
    print(f"weight-averaging update of the recipe's VLA ({res['weights']:,} weights, {args.threads} threads):")
    print(f"  per tensor (get_ema_avg_fn, Lightning's EMAWeightAveraging): {res['per_tensor_s'] * 1e3:7.1f} ms")
    print(f"  foreach lerp (get_ema_multi_avg_fn, the recipe):             {res['foreach_s'] * 1e3:7.1f} ms "
          f"({res['per_tensor_s'] / res['foreach_s']:.1f}x faster)")
    print(f"  the two averages differ by at most {res['max_abs_difference']:.2e} after {args.updates} updates")
    print(f"  load average (1 min) before/after: {load:.2f} / {os.getloadavg()[0]:.2f}")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
