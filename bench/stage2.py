"""Stage-2 cost on CPU: the tiny VLA's (`model=vla`) training step on a stage-2 batch already in memory, and the
policy's `get_action` latency (one GR00T observation, and a batch of 8) — what the closed-loop evaluation pays per
chunk of 16 steps.

    python bench/stage2.py              # batch 8, 10 timed steps after 2 of warm-up
    python bench/stage2.py --quick

Batches are synthetic but on the contract (a 128x128 ego frame through the GR-1 transform, 29-d state and action in
the released key order, code targets of the GALA tokenizer's shape), so no corpus is needed. Prints a table with
the load average (other processes share the cores: quote it with the figures) and writes bench/results/stage2.json.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))  # bench/stage1.py: compose
os.environ.setdefault("GALA_ROOT", str(REPO))

from gala_exp.contracts.gr1 import RELEASED_KEYS as KEYS  # noqa: E402  (the released (key, dim) order)


def build(tmp: Path):
    import hydra

    from gala_exp.processors.stage2 import ActionNormalizer
    from stage1 import compose

    cfg = compose(["model=vla", "model.stage1=null",
                   "model.bridge_streams=[{name: visual, num_tokens: 4, codebook_size: 16},"
                   "{name: geometric, num_tokens: 4, codebook_size: 8}]", f"paths.work_dir={tmp}"])
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    g = np.random.default_rng(0)
    norm = ActionNormalizer.fit(g.normal(size=(256, 29)), None, KEYS)
    module.model.metadata = {"gr1_fourier": {"embodiment_id": 24, "action": norm.to_dict(),
                                             "state_keys": [list(k) for k in KEYS]}}
    return module


def batch(B: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    mask = torch.zeros(B, 16, 128, dtype=torch.bool)
    mask[..., :29] = True
    state_mask = torch.zeros(B, 128, dtype=torch.bool)
    state_mask[:, :58] = True
    return {"image": torch.randint(0, 256, (B, 224, 224, 3), dtype=torch.uint8, generator=g),
            "language": ["pick the can from the plate and place it in the bin"] * B,
            "state": torch.randn(B, 128, generator=g) * state_mask, "state_mask": state_mask,
            "action": torch.randn(B, 16, 128, generator=g) * mask, "action_mask": mask,
            "embodiment_id": torch.full((B,), 24), "has_action": torch.ones(B, dtype=torch.bool),
            "code_targets": torch.randint(0, 8, (B, 8), generator=g)}


def obs(seed: int = 0) -> dict:
    g = np.random.default_rng(seed)
    o = {f"state.{k}": g.normal(size=d) * 0.2 for k, d in KEYS}
    o["video.ego_view"] = g.integers(0, 256, (128, 128, 3), dtype=np.uint8)
    o["annotation.human.coarse_action"] = "unlocked_waist: pick the can from the plate and place it in the bin"
    return o


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    steps, warm = (3, 1) if args.quick else (10, 2)
    tmp = REPO / "bench" / "results" / "tmp"
    module = build(tmp)
    opt = torch.optim.AdamW(module.param_groups(), lr=5e-5)
    module.train()
    b = batch(8)

    def step():
        opt.zero_grad(set_to_none=True)
        module.losses(b)["loss"].backward()
        opt.step()

    for _ in range(warm):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    step_s = (time.perf_counter() - t) / steps

    from gala_exp.contracts.gr00t import ACTION_HORIZON
    from gala_exp.policies.vla import VLAPolicy

    module.eval()
    policy = VLAPolicy(module)
    one = obs()
    eight = {k: (np.stack([obs(i)[k] for i in range(8)])[:, None] if not isinstance(one[k], str) else [one[k]] * 8)
             for k in one}
    out = {}
    for name, o in (("get_action_b1_s", one), ("get_action_b8_s", eight)):
        policy.get_action(o)
        t = time.perf_counter()
        for _ in range(steps):
            policy.get_action(o)
        out[name] = (time.perf_counter() - t) / steps
    la = os.getloadavg()
    res = {"threads": torch.get_num_threads(), "batch": 8, "train_step_s": step_s, **out,
           "per_env_step_s_b1": out["get_action_b1_s"] / ACTION_HORIZON, "load_avg": la}
    print(f"tiny VLA on CPU, {res['threads']} threads, load avg {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}")
    print(f"{'training step (batch 8, fwd+bwd+AdamW)':<44}{step_s:>8.3f} s")
    print(f"{'get_action, 1 observation (4 Euler steps)':<44}{out['get_action_b1_s']:>8.3f} s  "
          f"({res['per_env_step_s_b1'] * 1e3:.1f} ms per env step of its 16-step chunk)")
    print(f"{'get_action, 8 observations':<44}{out['get_action_b8_s']:>8.3f} s  "
          f"({out['get_action_b8_s'] / 8:.3f} s each)")
    path = REPO / "bench" / "results" / "stage2.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    main()
