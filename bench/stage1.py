"""Stage-1 throughput on CPU, like for like: per model of `experiment=stage1`, the optimisation step on a batch already
in memory vs the step fed by the real loader, as `python run.py experiment=stage1` runs it. With a GPU present it
also measures `stage1_paper` shapes (per-GPU batch 8, 1,024 points, bf16-mixed) on synthetic contract batches.

    python bench/stage1.py                 # all five models, mini corpus (built on first use)
    python bench/stage1.py --quick         # fewer steps, two models
    python bench/stage1.py data.frame_cache=false   # any config override (here: decode every pair's frames)

Per model, in the run's own settings (`torch_threads` and `trainer.precision` from the config, as the run takes them
— bf16-mixed where the CPU has bf16 instructions; the data config's
`num_workers` DataLoader workers at 1 thread each, decoding beside the step on the same cores):

- in memory: forward + backward + AdamW on batches made beforehand, `dm.make_geometry` already applied;
- real loader: the fit loop's iteration — wait for the loader's next batch, `make_geometry` (on-device point clouds
  and augmentation; here on the CPU), the same step — split into those three parts. The gap to "in memory" is
  wait + geometry + (step beside the loader - step alone): what the worker's decoding costs the step.

Both run after a warm-up (worker start-up, the prefetched first batches, first-call initialisations), alternating
in `--rounds` blocks (medians reported) so that load from other processes falls on both alike. Writes
bench/results/stage1.json and prints a table with the load average (other processes share the cores: quote it).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf


REPO = Path(__file__).resolve().parents[1]
os.environ.setdefault("GALA_ROOT", str(REPO))
os.environ.setdefault("MUJOCO_GL", "egl")

from gala_exp.models import methods  # noqa: E402  (after the environment above)

MODELS = list(methods.names())  # every registered method, in table order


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


def make_step(model, device: str = "cpu", precision: str | None = None):
    """-> one(batch): an optimisation step (forward + backward + the model's AdamW), as the fit loop runs it."""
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

    return one


def step_time(model, batches, n_steps: int, device: str = "cpu", precision: str | None = None) -> float:
    """Seconds per optimisation step on batches already in memory (geometry applied): compute only."""
    one = make_step(model, device, precision)
    one(batches[0])  # warm-up
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for i in range(n_steps):
        one(batches[i % len(batches)])
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / n_steps


def in_memory(one, batches, n_steps: int) -> float:
    t0 = time.perf_counter()
    for i in range(n_steps):
        one(batches[i % len(batches)])
    return (time.perf_counter() - t0) / n_steps


def with_loader(one, dm, it, n_steps: int) -> dict:
    """The fit loop's iteration, n_steps times: loader wait, make_geometry, step (seconds per step, each part)."""
    wait = geom = step = 0.0
    t_start = time.perf_counter()
    for _ in range(n_steps):
        t0 = time.perf_counter()
        raw = next(it)
        t1 = time.perf_counter()
        b = dm.make_geometry(raw, train=True)
        t2 = time.perf_counter()
        one(b)
        t3 = time.perf_counter()
        wait, geom, step = wait + t1 - t0, geom + t2 - t1, step + t3 - t2
    total = time.perf_counter() - t_start
    return {"total_s": total / n_steps, "wait_s": wait / n_steps, "geometry_s": geom / n_steps,
            "step_s": step / n_steps}


def measure_model(dm, model, batches, n_steps: int, rounds: int, warmup: int, precision: str | None = None) -> dict:
    """In-memory step vs the real-loader iteration of one model (module docstring), after a warm-up."""
    one = make_step(model, precision=precision)
    it = iter(dm.train_dataloader())
    for _ in range(warmup):  # worker start-up, its prefetched batches, first calls of the step and the geometry
        one(dm.make_geometry(next(it), train=True))
    mem, real = [], []
    for _ in range(rounds):
        mem.append(in_memory(one, batches, n_steps))
        real.append(with_loader(one, dm, it, n_steps))
    del it
    # medians over the rounds: a burst of load from another process spoils one block, not the figure
    m = float(np.median(mem))
    r = {k: float(np.median([x[k] for x in real])) for k in real[0]}
    return {"in_memory_step_s": m, "real_loader_s": r["total_s"], "gap_s": r["total_s"] - m,
            "gap_fraction": r["total_s"] / m - 1.0, "wait_s": r["wait_s"], "geometry_s": r["geometry_s"],
            "step_beside_loader_s": r["step_s"], "step_slowdown_s": r["step_s"] - m}


def precision_pair(model, batches, n_steps: int, rounds: int, precision: str) -> dict:
    """The in-memory step in the run's precision and in fp32, in alternating blocks (medians): what the run's
    precision buys. The two copies start from the same weights and see the same batches."""
    import copy

    runs = {precision: make_step(copy.deepcopy(model), precision=precision),
            "32-true": make_step(copy.deepcopy(model), precision=None)}
    for one in runs.values():
        one(batches[0])
    times = {k: [] for k in runs}
    for _ in range(rounds):
        for k, one in runs.items():
            times[k].append(in_memory(one, batches, n_steps))
    run_s, fp32_s = float(np.median(times[precision])), float(np.median(times["32-true"]))
    return {"in_memory_fp32_s": fp32_s, "in_memory_run_precision_s": run_s, "precision_speedup": fp32_s / run_s}


def paper_shapes_on_gpu(models, n_steps: int) -> dict:
    """`stage1_paper` shapes on one GPU: per-GPU batch 8, 2 views of 224x224, 1,024 points per hand, bf16-mixed,
    DINOv2-S/14 (randomly initialised: the timing does not depend on the weights), on synthetic contract batches."""
    import hydra

    from gala_exp.synth.batches import contract_batch as make_batch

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
    ap.add_argument("--quick", action="store_true", help="two models, fewer steps")
    ap.add_argument("--threads", type=int, default=None, help="intra-op threads (default: the config's torch_threads)")
    ap.add_argument("--rounds", type=int, default=None, help="alternating in-memory / real-loader blocks per model")
    ap.add_argument("overrides", nargs="*", help="config overrides after experiment=stage1 (e.g. data.frame_cache=false)")
    args = ap.parse_args(argv)
    import hydra

    models = MODELS[:2] if args.quick else MODELS
    n_steps, rounds, warmup = (4, 3, 4) if args.quick else (6, 5, 4)
    rounds = args.rounds or rounds
    cfg = compose(["experiment=stage1", *args.overrides])
    threads = args.threads or cfg.get("torch_threads")
    if threads:  # as tasks.main does for the run
        torch.set_num_threads(int(threads))
    precision = str(cfg.trainer.precision)  # the run's (experiment=stage1: ${gala:cpu_precision})
    results = {"threads": torch.get_num_threads(), "precision": precision, "num_workers": int(cfg.data.num_workers),
               "frame_cache": bool(cfg.data.get("frame_cache", False)), "overrides": list(args.overrides),
               "n_steps": n_steps, "rounds": rounds, "warmup": warmup, "cpus": os.cpu_count(), "models": {}}
    dm = hydra.utils.instantiate(cfg.data)
    dm.prepare_data()
    t0 = time.perf_counter()
    dm.setup("fit")
    results["setup_s"] = time.perf_counter() - t0
    bs = int(cfg.data.batch_size)
    it = iter(dm.train_dataloader())
    batches = [dm.make_geometry(next(it), train=True) for _ in range(4)]
    del it
    results["load_avg_start"] = os.getloadavg()
    base_data = OmegaConf.to_container(cfg.data, resolve=True)
    for name in models:
        mcfg = compose(["experiment=stage1", f"model={name}", *args.overrides])
        torch.manual_seed(0)
        model = hydra.utils.instantiate(mcfg.model)
        model.log = lambda *a, **k: None  # outside a Trainer; logging is not what is timed
        model.log_dict = lambda *a, **k: None
        mdm, mbatches = dm, batches
        if OmegaConf.to_container(mcfg.data, resolve=True) != base_data:  # e.g. METIS: data.keypoint_frame=start
            mdm = hydra.utils.instantiate(mcfg.data)
            mdm.prepare_data()
            mdm.setup("fit")
            mit = iter(mdm.train_dataloader())
            mbatches = [mdm.make_geometry(next(mit), train=True) for _ in range(4)]
            del mit
        r = measure_model(mdm, model, mbatches, n_steps, rounds, warmup, precision)
        r["samples_per_s"] = bs / r["real_loader_s"]
        if precision != "32-true":  # the peer path: the same in-memory step in fp32, alternating with the run's
            r.update(precision_pair(model, mbatches, n_steps, rounds, precision))
        results["models"][name] = r
    results["load_avg"] = os.getloadavg()
    if torch.cuda.is_available():
        results["gpu"] = paper_shapes_on_gpu(models, n_steps)
    la = results["load_avg"]
    print(f"threads={results['threads']} precision={precision} workers={results['num_workers']} "
          f"frame_cache={results['frame_cache']} "
          f"batch={bs} cpus={results['cpus']} load avg (1/5/15 min) at the end {la[0]:.2f} {la[1]:.2f} {la[2]:.2f} "
          f"(other processes share the cores)")
    print(f"{'model':<19}{'in memory':>10}{'real':>9}{'gap':>8}   {'= wait':>7}{'+ geom':>8}{'+ step slower':>14}  (s/step)")
    for name, r in results["models"].items():
        print(f"{name:<19}{r['in_memory_step_s']:>10.3f}{r['real_loader_s']:>9.3f}{100 * r['gap_fraction']:>7.1f}%"
              f"   {r['wait_s']:>7.3f}{r['geometry_s']:>8.3f}{r['step_slowdown_s']:>14.3f}")
    for name, r in results["models"].items():
        if "precision_speedup" in r:
            print(f"{name:<19}in memory, {precision} {r['in_memory_run_precision_s']:.3f} vs fp32 "
                  f"{r['in_memory_fp32_s']:.3f} s/step: {r['precision_speedup']:.2f}x")
    out = REPO / "bench" / "results" / "stage1.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=2))
    return results


if __name__ == "__main__":
    main()
