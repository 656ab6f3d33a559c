"""Stage-1 throughput: samples/s and step time of `experiment=stage1` per model on CPU, beside the DataModule's
batches/s (the data issue's goal: the loader delivers >= 3x what the step consumes). With a GPU present it also
measures `stage1_paper` shapes (per-GPU batch 8, 1,024 points, bf16-mixed) on synthetic contract batches.

    python bench/stage1.py                 # all five models, mini corpus (built on first use)
    python bench/stage1.py --quick         # fewer steps, two models
Writes bench/results/stage1.json and prints a table. Ratios are taken within this one run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch


REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
os.environ.setdefault("GALA_ROOT", str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

MODELS = ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"]


def compose(overrides):
    from hydra import compose as hcompose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    import gala_exp.config  # noqa: F401  (registers the schemas and the resolver conf/ names)

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        cfg = hcompose(config_name="config", overrides=[f"paths.output_dir={REPO}/bench/results/tmp",
                                                         f"paths.log_dir={REPO}/bench/results/tmp", *overrides])
    GlobalHydra.instance().clear()
    return cfg


def loader_rate(dm, n_batches: int) -> float:
    """Batches/s delivered by the train loader, including on-device geometry (on_after_batch_transfer)."""
    it = iter(dm.train_dataloader())
    next(it)  # worker start-up is not throughput
    t0 = time.perf_counter()
    for _ in range(n_batches):
        dm.make_geometry(next(it), train=True)
    return n_batches / (time.perf_counter() - t0)


def step_time(model, batches, n_steps: int, device: str = "cpu", precision: str | None = None) -> float:
    """Seconds per optimisation step (forward + backward + AdamW) on pre-made batches: compute only."""
    import hydra

    model = model.to(device).train()
    opt = hydra.utils.instantiate(model.hparams.optimizer)(params=[p for p in model.parameters() if p.requires_grad]) \
        if hasattr(model, "hparams") and "optimizer" in model.hparams and model.hparams.optimizer is not None \
        else torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=1e-4)
    ctx = (torch.autocast(device_type=device.split(":")[0], dtype=torch.bfloat16) if precision == "bf16-mixed"
           else torch.autocast(device_type="cpu", enabled=False))

    def one(b):
        with ctx:
            out = model.training_step(b, 0)
        loss = out["loss"] if isinstance(out, dict) else out
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    one(batches[0])  # warm-up
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for i in range(n_steps):
        one(batches[i % len(batches)])
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / n_steps


def paper_shapes_on_gpu(models, n_steps: int) -> dict:
    """`stage1_paper` shapes on one GPU: per-GPU batch 8, 2 views of 224x224, 1,024 points per hand, bf16-mixed,
    DINOv2-S/14 (randomly initialised: the timing does not depend on the weights), on synthetic contract batches."""
    import hydra

    sys.path.insert(0, str(REPO / "tests" / "models"))
    from test_latent_action import make_batch

    out = {"device": torch.cuda.get_device_name(0)}
    batch = make_batch(B=8, V=2, H=224, W=224, N=1024, K=11, J=12, seed=0)
    batch = {k: v.cuda() if torch.is_tensor(v) else v for k, v in batch.items()}
    for name in models:
        over = ["experiment=stage1_paper", f"model={name}", "model.visual_encoder.weights=null",
                "model.visual_encoder.random_init=true", "data.num_views=2"]
        torch.manual_seed(0)
        model = hydra.utils.instantiate(compose(over).model)
        model.log = lambda *a, **k: None
        model.log_dict = lambda *a, **k: None
        dt = step_time(model, [batch], n_steps, device="cuda", precision="bf16-mixed")
        out[name] = {"step_s": dt, "samples_per_s": 8 / dt}
        print(f"GPU {name:<20} {dt * 1e3:8.1f} ms/step  {8 / dt:8.1f} samples/s (batch 8, 1024 pts, bf16)")
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    args = ap.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    import hydra

    models = MODELS[:2] if args.quick else MODELS
    n_steps, n_load = (5, 10) if args.quick else (20, 40)
    results = {"threads": torch.get_num_threads(), "load_avg": os.getloadavg(), "models": {}}
    cfg = compose(["experiment=stage1"])
    dm = hydra.utils.instantiate(cfg.data)
    dm.prepare_data()
    dm.setup("fit")
    bs = int(cfg.data.batch_size)
    results["loader_batches_per_s"] = loader_rate(dm, n_load)
    it = iter(dm.train_dataloader())
    batches = [dm.make_geometry(next(it), train=True) for _ in range(4)]
    for name in models:
        mcfg = compose(["experiment=stage1", f"model={name}"])
        torch.manual_seed(0)
        model = hydra.utils.instantiate(mcfg.model)
        model.log = lambda *a, **k: None  # outside a Trainer; logging is not what is timed
        model.log_dict = lambda *a, **k: None
        dt = step_time(model, batches, n_steps)
        results["models"][name] = {"step_s": dt, "samples_per_s": bs / dt, "steps_per_s": 1 / dt,
                                   "loader_over_step": results["loader_batches_per_s"] * dt}
    if torch.cuda.is_available():
        results["gpu"] = paper_shapes_on_gpu(models, n_steps)
    print(f"threads={results['threads']} load={results['load_avg'][0]:.1f} batch={bs}")
    print(f"DataModule: {results['loader_batches_per_s']:.2f} batches/s ({results['loader_batches_per_s'] * bs:.0f} samples/s)")
    print(f"{'model':<20}{'step (s)':>10}{'samples/s':>12}{'loader/step':>13}")
    for name, r in results["models"].items():
        print(f"{name:<20}{r['step_s']:>10.3f}{r['samples_per_s']:>12.1f}{r['loader_over_step']:>12.1f}x")
    out = REPO / "bench" / "results" / "stage1.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
