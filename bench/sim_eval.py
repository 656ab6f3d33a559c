"""The closed-loop evaluation end to end: App. C's protocol through ``gala_exp.eval.rollout.evaluate`` with a VLA
policy, against the raw env + policy time of the same episodes.

    python bench/sim_eval.py                       # zoo:gala_vla.mini, 1 episode per task, 2 workers
    python bench/sim_eval.py --policy <ckpt> --episodes 2

1. raw: each episode run in this process by ``run_episode`` on an env built beforehand (env step + render at the
   queries + the policy's queries, nothing else): the floor the evaluator's own work is measured against.
2. the evaluator in this process (``workers=0``): its overhead over raw = recording, milestones, the episodes'
   file, the tables (env builds are counted apart: one per task and worker, once per evaluation).
3. the evaluator with 2 workers, as it ships (each worker's torch at one thread: ``one_thread_per_worker``).
4. the same with each worker's torch at one thread per core, as a worker had it before (its policy factory
   imported torch before the worker set ``OMP_NUM_THREADS``): 2 workers x 2 threads spinning on 2 cores.

A policy that fails runs every episode to App. C's 720 steps, the evaluation's costliest case. Writes
bench/results/sim_eval.json.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from gala_exp.contracts.rollout import run_episode
from gala_exp.envs.gr1_tabletop import SimEnvFactory
from gala_exp.eval.rollout import evaluate
from gala_exp.policies.vla import VLAPolicy

RESULTS = Path(__file__).resolve().parent / "results" / "sim_eval.json"
TASKS = ("gala_sim/PnPCanFromPlateToBin", "gala_sim/PnPCanFromCuttingboardToPan",
         "gala_sim/PnPCanFromPlacematToBasket", "gala_sim/PnPCanToBoxClose")


def per_core_policy(source: str, seed: int) -> VLAPolicy:
    """The policy with torch's pool at one thread per core, as a worker had it before one_thread_per_worker."""
    import torch

    torch.set_num_threads(os.cpu_count() or 1)
    return VLAPolicy(source, seed=seed)


def episode_seconds(out: Path) -> list[float]:
    return [json.loads(line)["seconds"] for line in (out / "episodes.jsonl").read_text().splitlines()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--policy", default="zoo:gala_vla.mini", help="zoo:<name> or a stage-2 checkpoint")
    parser.add_argument("--episodes", type=int, default=1, help="per task")
    parser.add_argument("--seed", type=int, default=42)
    args = parser.parse_args()
    import torch

    factory = SimEnvFactory(image_size=128, render=True, max_steps=720)
    res: dict = {"policy": args.policy, "episodes_per_task": args.episodes, "tasks": list(TASKS),
                 "cpus": os.cpu_count(), "loadavg_before": os.getloadavg()[0]}
    torch.set_num_threads(1)  # the raw and in-process rows at one thread, as a worker computes
    policy = VLAPolicy(args.policy, seed=args.seed)
    envs = {t: factory(t) for t in TASKS}
    raw, steps = [], 0
    for t in TASKS:
        for e in range(args.episodes):
            t0 = time.perf_counter()
            rec, _ = run_episode(envs[t], policy, task=t, episode=e, seed=args.seed)
            raw.append(time.perf_counter() - t0)
            steps += rec.steps
    for env in envs.values():
        env.close()
    res["raw_episode_s"], res["steps"] = raw, steps
    common = dict(tasks=TASKS, episodes=args.episodes, seed=args.seed, env_factory=factory, videos_per_task=0,
                  progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        runs = {"in_process": (policy, 0),
                "workers2": (functools.partial(VLAPolicy, args.policy, seed=args.seed), 2),
                "workers2_torch_per_core": (functools.partial(per_core_policy, args.policy, args.seed), 2)}
        for name, (pol, workers) in runs.items():
            out = Path(tmp) / name
            t0 = time.perf_counter()
            evaluate(pol, out_dir=out, workers=workers, **common)
            res[f"{name}_wall_s"] = time.perf_counter() - t0
            res[f"{name}_episode_s"] = episode_seconds(out)
    res["loadavg_after"] = os.getloadavg()[0]
    n = len(raw)
    mean = {k: sum(res[f"{k}_episode_s"]) / n for k in runs}
    raw_mean = sum(raw) / n
    print(f"{n} episodes ({steps} env steps), policy {args.policy}; load {res['loadavg_before']:.2f} -> "
          f"{res['loadavg_after']:.2f} on {os.cpu_count()} CPUs")
    print(f"{'path':<48} {'s per episode':>14} {'vs raw':>8} {'wall (s)':>9}")
    print(f"{'raw: run_episode on a built env, this process':<48} {raw_mean:>14.2f} {1.0:>8.2f} {sum(raw):>9.1f}")
    labels = {"in_process": "evaluate, workers=0", "workers2": "evaluate, 2 workers (as shipped)",
              "workers2_torch_per_core": "evaluate, 2 workers, torch per core (before)"}
    for k, label in labels.items():
        print(f"{label:<48} {mean[k]:>14.2f} {mean[k] / raw_mean:>8.2f} {res[k + '_wall_s']:>9.1f}")
    print(f"2 workers: one thread each is {mean['workers2_torch_per_core'] / mean['workers2']:.2f}x faster per "
          f"episode than a per-core pool each")
    res["mean_episode_s"] = {"raw": raw_mean, **mean}
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
