"""The fresh-machine robustness sweep: every test that trains, samples or thresholds a stochastic result,
over 5 seeds x ATEN_CPU_CAPABILITY=default|avx2 x 1|2 torch threads (other CPUs' kernels and reduction orders).

    python scripts/robustness_sweep.py                 # the whole sweep (~30-60 min on 2 cores)
    python scripts/robustness_sweep.py --combos 1      # one combination (default kernel, 1 thread)
    python scripts/robustness_sweep.py -k overfit      # a subset of the tests (pytest -k)

Each combination runs pytest once (slow tests included: they hold the other seeds) with a junit-xml report; the
tests record their thresholded values with `gala_testing.record_margin`. Prints, per test and measured quantity,
the pass count and the worst margin over the combinations (bound / value for an upper bound, value / bound for a
lower one: how many times inside its bound the worst result landed), and writes bench/results/robustness.json.

The sweep fails (exit 1) when a test fails in any combination, when a combination's pytest run crashes (its
return code is neither 0 nor 1, or it wrote no report: nothing it would have measured counts as passed), and when
a test is skipped in every combination (it measured nothing).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# The stochastic tests: trained or sampled results against thresholds. Each holds its own seeds (the default suite
# runs one, the `slow` variants the rest).
TESTS = [
    "tests/models/test_latent_action.py::test_overfit_two_samples_geometric_latent_carries_the_motion",
    "tests/models/test_latent_action.py::test_overfit_geometric_latent_holds_for_other_seeds",
    "tests/models/test_latent_action.py::"
    "test_overfit_two_samples_visual_latent_carries_the_motion_and_targets_do_not_collapse",
    "tests/models/test_negative_controls.py",
    "tests/eval/test_probe_controls.py",
    "tests/framework/test_ddp_equivalence.py",
    "tests/geometry",           # sampling statistics (areas, banks, resampling) against closed forms
    "tests/data/test_sampler.py",  # chi-square tests of the pair samplers at fixed seeds
    "tests/models/vla/test_vla_action_head.py::test_the_tiny_head_learns_actions_from_the_state",
    "tests/zoo",                # every card's fingerprint re-measured under other kernels and thread counts
]
KERNELS = ("default", "avx2")
CRASH = "<the pytest run itself>"
THREADS = (1, 2)


def margin(value: float, bound: float, below: bool) -> float:
    if below:
        return math.inf if value <= 0 < bound else bound / value if value > 0 else math.nan
    return value / bound if bound > 0 else math.nan


def run_combo(kernel: str, threads: int, tests: list[str], extra: list[str], out: Path) -> dict:
    env = {**os.environ, "ATEN_CPU_CAPABILITY": kernel, "GALA_TEST_THREADS": str(threads),
           "OMP_NUM_THREADS": str(threads)}
    xml = out / f"junit_{kernel}_{threads}t.xml"
    cmd = [sys.executable, "-m", "pytest", "-m", "", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}",
           *tests, *extra]
    t0 = time.time()
    if xml.exists():
        xml.unlink()  # a report left by an earlier sweep must not stand in for this run's
    proc = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True)
    tail = proc.stdout.strip().splitlines()[-1:] if proc.stdout.strip() else []
    print(f"[{kernel}, {threads} thread(s)] rc {proc.returncode}: {' '.join(tail)} ({time.time() - t0:.0f} s)",
          flush=True)
    results = {}
    # pytest: 0 all passed, 1 some failed; anything else (interrupted, internal error, usage, no tests collected)
    # or no report means the run measured nothing
    if proc.returncode not in (0, 1) or not xml.exists():
        print(proc.stdout[-3000:], proc.stderr[-3000:])
        return {CRASH: {"failed": True, "skipped": False, "margins": {}, "returncode": proc.returncode}}
    for case in ET.parse(xml).getroot().iter("testcase"):
        name = f"{case.get('classname')}::{case.get('name')}"
        failed = case.find("failure") is not None or case.find("error") is not None
        skipped = case.find("skipped") is not None
        props = {}
        for p in case.iter("property"):
            if p.get("name", "").startswith("margin:"):
                d = json.loads(p.get("value"))
                props.setdefault(p.get("name")[7:], []).append(d)
        results[name] = {"failed": failed, "skipped": skipped, "margins": props}
    return results


def summarise(runs: dict[str, dict]) -> tuple[dict[str, dict], int]:
    """{combination: run_combo's results} -> ({test: passed, failed combinations, skipped, worst margins, status},
    the number of tests that fail the sweep: failed somewhere, or skipped in every combination)."""
    summary: dict[str, dict] = {}
    for combo, results in runs.items():
        for test, r in results.items():
            s = summary.setdefault(test, {"passed": 0, "failed": [], "skipped": 0, "margins": {}})
            if r["skipped"]:
                s["skipped"] += 1
            elif r["failed"]:
                s["failed"].append(combo)
            else:
                s["passed"] += 1
            for qty, values in r["margins"].items():
                for v in values:
                    m = margin(v["value"], v["bound"], v["below"])
                    worst = s["margins"].get(qty)
                    if worst is None or m < worst["margin"]:
                        s["margins"][qty] = {"margin": m, "value": v["value"], "bound": v["bound"],
                                             "below": v["below"], "combo": combo}
    failed = 0
    for s in summary.values():
        never_ran = s["passed"] == 0 and not s["failed"]
        s["status"] = ("FAIL " + ",".join(s["failed"]) if s["failed"] else
                       "FAIL skipped everywhere" if never_ran else "ok")
        failed += bool(s["failed"]) or never_ran
    return summary, failed


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--combos", type=int, default=None, help="run only the first N combinations")
    ap.add_argument("-k", default=None, help="pytest -k expression")
    args = ap.parse_args()
    out = REPO / "bench" / "results"
    out.mkdir(parents=True, exist_ok=True)
    combos = list(itertools.product(KERNELS, THREADS))[: args.combos]
    extra = ["-k", args.k] if args.k else []
    runs = {f"{k}/{t}t": run_combo(k, t, TESTS, extra, out) for k, t in combos}

    summary, failed = summarise(runs)
    for test, s in summary.items():
        print(f"{s['status']:<6} {s['passed']} passed  {test}")
        for qty, w in sorted(s["margins"].items()):
            rel = "<" if w["below"] else ">"
            slack = w["bound"] - w["value"] if w["below"] else w["value"] - w["bound"]
            print(f"         worst {w['margin']:.3g}x inside (slack {slack:.3g}): {qty} = {w['value']:.4g} {rel} "
                  f"{w['bound']:.4g} ({w['combo']})")
    (out / "robustness.json").write_text(json.dumps({"combos": list(runs), "summary": summary}, indent=2))
    print(f"wrote {out / 'robustness.json'}; {failed} test(s) failed somewhere")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
