"""Closed-loop success and the denoised action error against the training step of one stage-2 run.

::

    python -m gala_exp.eval.learning_curve <run dir> [--episodes 10] [--steps 1000 2000 ...] [-- <overrides>]

For every checkpoint ``<run>/checkpoints/step*.ckpt`` (or the ``--steps`` given), the embedded suite's closed loop
(``python run.py experiment=eval evaluator=sim_mini ckpt_path=<ckpt> evaluator.episodes=N``, the evaluator's own
seed) runs into ``<run>/curve/step<N>/`` unless its ``sim/metrics.json`` is already there (so a killed curve
resumes); extra Hydra overrides follow ``--`` (the privileged control: ``evaluator.env.privileged=true``).
``val/denoised_action_mse`` and its baselines come from the run's ``csv/metrics.csv``, at the validation of each
checkpoint's step. Writes ``<run>/learning_curve.png`` (success per task and their mean with Wilson 95% intervals,
and the denoised error beside the copy-the-state and mean-action baselines) and ``<run>/learning_curve.csv``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = ["checkpoints", "collect", "main", "plot", "validation_rows"]

_STEP = re.compile(r"step(\d+)\.ckpt$")
VAL_KEYS = ("val/denoised_action_mse", "val/baseline_copy_state_mse", "val/baseline_mean_action_mse",
            "val/bridge_accuracy", "val/bridge_majority_accuracy")


def checkpoints(run: Path) -> dict[int, Path]:
    """step -> checkpoint file of ``<run>/checkpoints/step<N>.ckpt`` (``experiment=stage2``'s names)."""
    out = {}
    for p in sorted((run / "checkpoints").glob("step*.ckpt")):
        m = _STEP.search(p.name)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def validation_rows(run: Path) -> dict[int, dict[str, float]]:
    """step -> the ``VAL_KEYS`` logged at that step's validation (Lightning logs a validation at step s - 1 for a
    check after s training steps; both are looked up)."""
    path = run / "csv" / "metrics.csv"
    if not path.is_file():
        return {}
    out: dict[int, dict[str, float]] = {}
    with path.open() as fh:
        for row in csv.DictReader(fh):
            vals = {k: float(row[k]) for k in VAL_KEYS if row.get(k) not in (None, "")}
            if vals and row.get("step") not in (None, ""):
                out.setdefault(int(float(row["step"])), {}).update(vals)
    return out


def _evaluate(ckpt: Path, out: Path, episodes: int, overrides: Sequence[str]) -> None:
    run_py = Path(__file__).resolve().parents[3] / "run.py"
    if not run_py.is_file():
        raise FileNotFoundError(f"run.py not found at {run_py}: run the curve from a checkout of gala-exp")
    cmd = [sys.executable, str(run_py), "experiment=eval", "evaluator=sim_mini", f"ckpt_path={ckpt}",
           f"evaluator.episodes={episodes}", f"hydra.run.dir={out}", *overrides]
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def collect(run: Path, steps: Sequence[int] | None = None, *, episodes: int = 10,
            overrides: Sequence[str] = (), evaluate: bool = True) -> list[dict]:
    """One row per checkpoint step: the closed-loop metrics (evaluated where missing, unless ``evaluate`` is
    false) and the validation metrics of that step."""
    ckpts = checkpoints(run)
    if steps:
        missing = sorted(set(steps) - set(ckpts))
        if missing:
            raise FileNotFoundError(f"no checkpoint for steps {missing} in {run / 'checkpoints'} "
                                    f"(has {sorted(ckpts)})")
        ckpts = {s: ckpts[s] for s in sorted(steps)}
    if not ckpts:
        raise FileNotFoundError(f"no step*.ckpt in {run / 'checkpoints'}")
    val = validation_rows(run)
    rows = []
    for step, ckpt in ckpts.items():
        out = run / "curve" / f"step{step:07d}"
        metrics = out / "sim" / "metrics.json"
        if not metrics.is_file() and evaluate:
            _evaluate(ckpt, out, episodes, overrides)
        row: dict = {"step": step}
        if metrics.is_file():
            rec = json.loads(metrics.read_text())
            row["success_mean"] = float(rec["metrics"]["success_rate_mean"])
            row["episodes"] = int(rec["metrics"]["episodes"])
            row["per_task"] = {t["task"]: t for t in rec["per_task"]}
        v = val.get(step - 1) or val.get(step) or {}
        row.update(v)
        rows.append(row)
    return rows


def plot(rows: Sequence[dict], path: Path, title: str = "") -> None:
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(10, 4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    steps = [r["step"] for r in rows]
    evald = [r for r in rows if "success_mean" in r]
    tasks = sorted({t for r in evald for t in r["per_task"]})
    for t in tasks:
        pts = [(r["step"], r["per_task"][t]) for r in evald if t in r["per_task"]]
        ax1.plot([s for s, _ in pts], [p["rate"] for _, p in pts], marker=".", lw=1, alpha=0.7,
                 label=f"{t.split('/')[-1]}")
    if evald:
        from gala_exp.eval.rollout import wilson_interval

        xs, ys = [r["step"] for r in evald], [r["success_mean"] for r in evald]
        lo, hi = [], []
        for r, y in zip(evald, ys):  # the pooled episodes' Wilson 95% interval around the mean over tasks
            k = sum(int(p["successes"]) for p in r["per_task"].values())
            n = sum(int(p["n"]) for p in r["per_task"].values())
            a, b = wilson_interval(k, n)
            lo.append(max(y - a, 0.0))
            hi.append(max(b - y, 0.0))
            ax1.annotate(f"n={n}", (r["step"], y), textcoords="offset points", xytext=(4, 6), fontsize=7)
        ax1.errorbar(xs, ys, yerr=[lo, hi], color="k", lw=2.2, marker="o", capsize=3,
                     label="mean over tasks (Wilson 95%, pooled)")
        n = sorted({p["n"] for r in evald for p in r["per_task"].values()})
        ax1.set_title(f"closed-loop success (n = {', '.join(map(str, n))} per task)", fontsize=9)
    ax1.set_ylim(-0.02, 1.02)
    ax1.set_xlabel("training step")
    ax1.set_ylabel("success rate")
    ax1.legend(fontsize=7)
    for key, style, label in (("val/denoised_action_mse", "o-", "denoised (4 Euler steps)"),
                              ("val/baseline_copy_state_mse", "--", "hold the joints"),
                              ("val/baseline_mean_action_mse", ":", "mean action")):
        pts = [(r["step"], r[key]) for r in rows if key in r and not math.isnan(r[key])]
        if pts:
            ax2.plot([s for s, _ in pts], [v for _, v in pts], style, label=label)
    ax2.set_yscale("log")  # the baselines can sit orders of magnitude apart (relative chunks: holding is far off)
    ax2.set_xlabel("training step")
    ax2.set_ylabel("validation MSE (normalised actions, log)")
    ax2.set_title("offline: denoised action error", fontsize=9)
    ax2.legend(fontsize=7)
    if steps:
        for ax in (ax1, ax2):
            ax.set_xlim(0, max(steps) * 1.05)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110)


def write_csv(rows: Sequence[dict], path: Path) -> None:
    tasks = sorted({t for r in rows for t in r.get("per_task", {})})
    head = ["step", "success_mean", "episodes", *VAL_KEYS, *[f"success/{t.split('/')[-1]}" for t in tasks]]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for r in rows:
            per = r.get("per_task", {})
            w.writerow([r["step"], r.get("success_mean", ""), r.get("episodes", ""),
                        *[r.get(k, "") for k in VAL_KEYS], *[per[t]["rate"] if t in per else "" for t in tasks]])


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    overrides: list[str] = []
    if "--" in argv:
        i = argv.index("--")
        argv, overrides = argv[:i], argv[i + 1:]
    ap = argparse.ArgumentParser(prog="python -m gala_exp.eval.learning_curve", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a stage-2 run directory (checkpoints/step*.ckpt, csv/metrics.csv)")
    ap.add_argument("--episodes", type=int, default=10, help="closed-loop episodes per task and checkpoint")
    ap.add_argument("--steps", type=int, nargs="*", help="checkpoint steps (default: every step*.ckpt)")
    ap.add_argument("--no-evaluate", action="store_true", help="plot what is there; run no evaluation")
    args = ap.parse_args(argv)
    rows = collect(args.run, args.steps, episodes=args.episodes, overrides=overrides,
                   evaluate=not args.no_evaluate)
    plot(rows, args.run / "learning_curve.png", title=str(args.run.name))
    write_csv(rows, args.run / "learning_curve.csv")
    for r in rows:
        print(f"step {r['step']:>6}: success {r.get('success_mean', float('nan')):.3f} "
              f"denoised {r.get('val/denoised_action_mse', float('nan')):.4f} "
              f"(hold {r.get('val/baseline_copy_state_mse', float('nan')):.4f})")
    print(f"wrote {args.run / 'learning_curve.png'} and {args.run / 'learning_curve.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
