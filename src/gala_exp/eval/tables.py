"""Sweep -> table (docs/design.md §13): every job's ``metrics.json``, grouped by its overrides minus the seed.

::

    <sweep_dir>/<job>/metrics.json  (+ .hydra/overrides.yaml)  ──collect──> job records (ok | failed | missing)
        ──aggregate──> one row per group: mean ± sample std (ddof = 1) and n per metric
        ──write_table──> table.md, table.csv, table.png  (in the sweep dir unless told otherwise)

Nothing is dropped silently: a job directory without ``metrics.json`` (killed, still running) or with status
``failed`` is a failed record, and a job the sweep's ``multirun.yaml`` asked for but that has no directory at all
is a ``missing`` record; both are counted per row and listed under the table. A group with one finished job
has std "n/a" (NaN in the CSV), never a crash.

Rows of a probe sweep are labelled with the paper's method names, in the paper's order (:mod:`gala_exp.models.methods`);
the md and png name the probe's metrics with their units (:data:`METRIC_LABELS`: "finger error (rad, revolute
joints)"), the csv keeps the metric keys (``finger_err_rad_mean``) for programs. A metric of
:data:`OPTIONAL_METRICS` (the wrist errors, the gripper opening error, the prismatic finger error) gets a column
only when some job has it: a probe split without grippers has no gripper column, rather than one of "n/a".

CLI: ``python -m gala_exp.eval.tables <sweep_dir> [<sweep_dir> ...] [--out DIR] [--metrics a b ...] [--ignore seed
...]`` (several sweeps: one table, their rows kept apart by their jobs' overrides, ``experiment=...``).
Simulation (App. C): ``python -m gala_exp.eval.tables --robocasa <run_dir> [<run_dir> ...]`` puts the per-task
success of closed-loop runs (:mod:`gala_exp.eval.rollout`'s ``per_task.csv``) beside GR00T N1.6's published
column (:func:`robocasa_table`).
Hydra hook: :class:`TableCallback` under ``hydra.callbacks`` writes the table when a multirun ends
(``conf/experiment/probe_table.yaml``). Hydra raises before ``on_multirun_end`` when a job failed, so after a
failure run the CLI (it lists the failed job) or re-run the sweep (finished jobs are skipped).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import statistics
import textwrap
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gala_exp.models import methods

log = logging.getLogger(__name__)

__all__ = ["METRIC_LABELS", "OPTIONAL_METRICS", "JobRecord", "Row", "TableCallback", "aggregate",
           "collect", "expected_jobs", "main", "robocasa_table", "write_table"]

METRICS_FILE = "metrics.json"
METHOD_KEY = "probe.method"
#: Override keys whose value is a registered method (gala_exp.models.methods, which also gives the rows' names and
#: order): the probe's, and App. C's stage-1 tokenizer choice.
METHOD_KEYS = (METHOD_KEY, "model/tokenizer")
#: Column headers of the probe's metrics (``gala_exp.models.probe.module``): the finger block is scored per unit.
METRIC_LABELS = {"pos_err_m": "wrist position error (m)", "rot_err_deg": "rotation error (deg)",
                 "finger_err_rad": "finger error (rad, revolute joints)",
                 "finger_err_m": "finger error (m, prismatic joints)",
                 "gripper_err_opening": "gripper opening error (normalised, [0, 1])",
                 # the probe's constant predictors (gala_exp.eval.probe.constant_baselines)
                 "baseline_mean_pos_err_m": "training-mean baseline: wrist (m)",
                 "baseline_mean_rot_err_deg": "training-mean baseline: rotation (deg)",
                 "baseline_mean_finger_err_rad": "training-mean baseline: finger (rad)",
                 "baseline_zero_pos_err_m": "no-motion baseline: wrist (m)",
                 "baseline_zero_rot_err_deg": "no-motion baseline: rotation (deg)",
                 "baseline_zero_finger_err_rad": "no-motion baseline: finger (rad)",
                 # App. C (experiment=app_c): closed loop, then the offline stage-2 numbers (gala_exp.eval.vla_offline)
                 "success_rate_mean": "closed-loop success rate",
                 "offline/denoised_action_mse": "denoised action MSE (normalised)",
                 "offline/baseline_mean_action_mse": "mean-action baseline MSE",
                 "offline/baseline_copy_state_mse": "copy-state baseline MSE",
                 "offline/bridge_accuracy": "bridge accuracy",
                 "offline/bridge_majority_accuracy": "bridge majority-code accuracy"}
#: Metrics only some probe splits have (their embodiments): no column when no job reports them (a split of grippers
#: scored on the opening alone has no wrist error either).
OPTIONAL_METRICS = ("pos_err_m", "rot_err_deg", "finger_err_m", "gripper_err_opening")


@dataclass
class JobRecord:
    """One sweep job: ``status`` "ok" | "failed" | "missing"; ``overrides`` as Hydra recorded them ("k=v")."""

    job_dir: str
    status: str
    overrides: list[str]
    seed: Any = None
    metrics: dict[str, Any] = field(default_factory=dict)
    error: str | None = None


@dataclass
class Row:
    """One group of jobs: ``stats[metric] = (mean, std, n)`` over its ok jobs (std NaN when n < 2)."""

    key: tuple[str, ...]
    label: str
    stats: dict[str, tuple[float, float, int]]
    n_ok: int
    failed: list[JobRecord]
    #: closed loop: (successes, episodes) summed over the ok jobs, when every one of them records both
    pooled: tuple[int, int] | None = None


# ---------------------------------------------------------------------------------------------------- collect
def _key(override: str) -> str:
    return override.split("=", 1)[0]


#: overrides that say how a job was computed, not which: a row never splits on them, and a job given one is the
#: job the sweep launched without it (App. C's ``fit_from``: a finished run of the same recipe reused; ``rerun``;
#: ``ckpt_path=last``: a killed job resumed from its own last checkpoint — another ``ckpt_path``, a start from
#: some other run's weights, is another job; the trainer's display settings — which App. C's job digest,
#: ``tasks.stage2_sim.job_inputs``, still counts, so a finished job re-run with another one is computed again)
JOB_ONLY = ("fit_from", "rerun", "trainer.enable_progress_bar", "trainer.enable_model_summary",
            "trainer.log_every_n_steps")
JOB_ONLY_OVERRIDES = ("ckpt_path=last",)


def _job_only(override: str) -> bool:
    return _key(override) in JOB_ONLY or override in JOB_ONLY_OVERRIDES


def _job_identity(overrides: Sequence[str]) -> frozenset[str]:
    return frozenset(o for o in overrides if not _job_only(o))


def _read_overrides(job_dir: Path) -> list[str] | None:
    path = job_dir / ".hydra" / "overrides.yaml"
    if not path.exists():
        return None
    from omegaconf import OmegaConf

    return [str(o) for o in OmegaConf.to_container(OmegaConf.load(path))]


def _job_dirs(root: Path) -> Iterable[Path]:
    """Directories under ``root`` that hold a job (``metrics.json`` or Hydra's ``.hydra/``), not descending into one."""
    for child in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if (child / METRICS_FILE).exists() or (child / ".hydra").is_dir():
            yield child
        else:
            yield from _job_dirs(child)


def _resolved(value: Any) -> Any:
    """A sweeper parameter as Hydra swept it: ``multirun.yaml`` keeps ``${gala:methods,sim},none`` unresolved, and
    the project's resolver gives its values; one that does not resolve here is kept as written."""
    if not (isinstance(value, str) and "${" in value):
        return value
    from omegaconf import OmegaConf

    from gala_exp.resolvers import register_resolver

    register_resolver()
    try:
        return str(OmegaConf.create({"v": value}).v)
    except Exception:  # another resolver (hydra:...) that exists only inside a Hydra run
        return value


def expected_jobs(sweep_dir: str | Path) -> list[list[str]] | None:
    """The override lists of every job the sweep launched, from its ``multirun.yaml`` (None if absent).

    Re-expands the sweep as Hydra's basic sweeper does: ``hydra.sweeper.params`` then the command-line overrides.
    """
    path = Path(sweep_dir) / "multirun.yaml"
    if not path.exists():
        return None
    from omegaconf import OmegaConf

    hydra_cfg = OmegaConf.load(path).get("hydra", {})
    sweeper = hydra_cfg.get("sweeper", {})
    if not str(sweeper.get("_target_", "BasicSweeper")).endswith("BasicSweeper"):
        log.info("%s: sweeper %s is not the basic one: missing jobs are not listed", path, sweeper.get("_target_"))
        return None
    params = sweeper.get("params") or {}
    params = OmegaConf.to_container(params, resolve=False) if OmegaConf.is_config(params) else dict(params)
    args = [f"{k}={_resolved(v)}" for k, v in params.items()]
    args += [str(o) for o in (hydra_cfg.get("overrides", {}).get("task") or [])]  # none in a hand-written file
    try:
        # Hydra's own expansion (its cartesian product and override precedence), not a re-implementation.
        from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
        from hydra.core.override_parser.overrides_parser import OverridesParser

        parsed = OverridesParser.create().parse_overrides(args)
        return [job for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]
    except Exception as exc:  # a Hydra without these internals, or overrides it cannot parse offline
        log.warning("could not re-expand the sweep of %s (%s): missing jobs are not listed", path, exc)
        return None


def collect(sweep_dir: str | Path) -> list[JobRecord]:
    """Every job of a sweep directory as a :class:`JobRecord` (module docstring: ok, failed or missing)."""
    root = Path(sweep_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"sweep directory {root} does not exist")
    records: list[JobRecord] = []
    for job in _job_dirs(root):
        overrides = _read_overrides(job)
        path = job / METRICS_FILE
        if not path.exists():
            records.append(JobRecord(str(job), "failed", overrides or [], error="no metrics.json (killed, or still "
                                                                                 "running)"))
            continue
        try:
            rec = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            records.append(JobRecord(str(job), "failed", overrides or [], error=f"unreadable metrics.json: {exc}"))
            continue
        status = "ok" if rec.get("status") == "ok" else "failed"
        over = [str(o) for o in rec.get("overrides") or overrides or []]
        records.append(JobRecord(str(job), status, over, rec.get("seed"), dict(rec.get("metrics") or {}),
                                 rec.get("error") if status == "failed" else None))
    expected = expected_jobs(root)
    if expected is not None:
        seen = {_job_identity(r.overrides) for r in records}
        for job in expected:
            if _job_identity(job) not in seen:
                records.append(JobRecord("", "missing", list(job), error="launched by the sweep, no job directory"))
    if not records:
        raise FileNotFoundError(f"no job directories (with metrics.json or .hydra/) under {root}")
    return records


# ---------------------------------------------------------------------------------------------------- aggregate
def _number(value: Any) -> float | None:
    """A metric value as float: numbers, and the "nan"/"inf" strings metrics.json holds for non-finite ones."""
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, str) and value.lower() in ("nan", "inf", "-inf", "+inf"):
        return float(value)
    return None


def _group_key(overrides: Sequence[str], group_by: Sequence[str] | None, ignore: Sequence[str]) -> tuple[str, ...]:
    if group_by is not None:
        wanted = set(group_by)
        return tuple(sorted(o for o in overrides if _key(o) in wanted))
    drop = set(ignore)
    return tuple(sorted(o for o in overrides if _key(o) not in drop and not _job_only(o)))


#: ``model/tokenizer=none``: the same VLA with the bridge switched off, App. C's baseline row (its label, last)
NO_LATENT_CHOICE = "none"
NO_LATENT_LABEL = "VLA without latent actions"


def _method_of(choice: str) -> str | None:
    """The registered method a method-key value names: the method itself (``gala``, ``probe.method=opfa``) or a
    tokenizer choice ``<method>_<tag>`` of its entry ``<method>.<tag>`` (``gala_wo_pc_sim``: GALA w/o PC trained
    with the simulator's frames); None for anything else."""
    if choice in methods.names():
        return choice
    head, _, tag = choice.rpartition("_")
    return head if head in methods.names() and tag else None


def _display(method: str) -> str:
    """The paper's name of a registered method or of a tokenizer choice of one (:func:`_method_of`), the
    no-latent baseline's label, else the name itself."""
    if method == NO_LATENT_CHOICE:
        return NO_LATENT_LABEL
    name = _method_of(method)
    return methods.get(name).display if name is not None else method


def _labels(keys: Sequence[tuple[str, ...]]) -> dict[tuple[str, ...], str]:
    """Row labels: the paper's method name, then the overrides that differ between groups."""
    common = set.intersection(*(set(k) for k in keys)) if keys else set()
    out = {}
    for key in keys:
        method = next((o.split("=", 1)[1] for o in key if _key(o) in METHOD_KEYS), None)
        rest = [o for o in key if o not in common and _key(o) not in METHOD_KEYS]
        name = _display(method) if method is not None else None
        label = ", ".join(rest) if rest else ""
        out[key] = (f"{name} ({label})" if label else name) if name else (label or "all")
    return out


def _order(key: tuple[str, ...], label: str) -> tuple[int, str]:
    method = next((o.split("=", 1)[1] for o in key if _key(o) in METHOD_KEYS), None)
    order = methods.names()  # the registry's order is the paper's table order; the no-latent baseline after them
    name = None if method is None else _method_of(method)
    rank = order.index(name) if name is not None else len(order) + (method == NO_LATENT_CHOICE)
    return rank, label


def _pooled(ok: Sequence[JobRecord]) -> tuple[int, int] | None:
    """(successes, episodes) over closed-loop jobs (``gala_exp.eval.rollout``'s metrics), None unless every job
    records both: a pooled count over some of a row's seeds would be another row's interval."""
    pairs = [(_number(r.metrics.get("successes")), _number(r.metrics.get("episodes"))) for r in ok]
    if not pairs or any(s is None or n is None or not (math.isfinite(s) and math.isfinite(n)) for s, n in pairs):
        return None
    successes, episodes = int(sum(s for s, _ in pairs)), int(sum(n for _, n in pairs))
    if not 0 <= successes <= episodes:
        raise ValueError(f"pooled closed-loop counts out of range: {successes} successes in {episodes} episodes")
    return successes, episodes


def aggregate(records: Sequence[JobRecord], group_by: Sequence[str] | None = None, *,
              ignore: Sequence[str] = ("seed",), metrics: Sequence[str] | None = None) -> list[Row]:
    """Group records and reduce each metric to (mean, sample std with ddof = 1, n) over the group's ok jobs.

    Args:
        records: from :func:`collect`.
        group_by: override keys that define a group (e.g. ``["probe.method"]``); None = every override except
            ``ignore`` (docs/design.md §13: "overrides minus seed").
        ignore: override keys left out of the group key when ``group_by`` is None.
        metrics: which metrics (default: every numeric metric of any ok job, in first-seen order).

    Returns rows in the paper's method order (then by label). A metric absent from some ok jobs of a group has a
    smaller n there; a group whose jobs all failed still has a row, with n = 0 and NaN statistics.
    """
    groups: dict[tuple[str, ...], list[JobRecord]] = {}
    for r in records:
        groups.setdefault(_group_key(r.overrides, group_by, ignore), []).append(r)
    if metrics is None:
        names: list[str] = []
        for r in records:
            if r.status == "ok":
                names += [k for k, v in r.metrics.items() if _number(v) is not None and k not in names]
        metrics = names
    labels = _labels(list(groups))
    rows = []
    for key, members in groups.items():
        ok = [r for r in members if r.status == "ok"]
        stats = {}
        for m in metrics:
            values = [v for v in (_number(r.metrics.get(m)) for r in ok) if v is not None]
            finite = all(math.isfinite(v) for v in values)  # a NaN/inf job makes the group's statistics NaN
            mean = statistics.fmean(values) if values and finite else math.nan
            std = statistics.stdev(values) if len(values) >= 2 and finite else math.nan
            stats[m] = (mean, std, len(values))
        rows.append(Row(key, labels[key], stats, len(ok), [r for r in members if r.status != "ok"], _pooled(ok)))
    return sorted(rows, key=lambda row: _order(row.key, row.label))


# ---------------------------------------------------------------------------------------------------- write
def _fmt(x: float) -> str:
    if math.isnan(x):
        return "n/a"
    return f"{x:.4g}"


def write_table(rows: Sequence[Row], out_dir: str | Path, *, title: str = "Sweep results") -> dict[str, Path]:
    """``table.md`` (mean ± std, n per metric, then the failed jobs), ``table.csv`` and ``table.png`` (bars with
    ±std error bars, one panel per metric) in ``out_dir``. Returns the three paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics = [m for m in dict.fromkeys(m for r in rows for m in r.stats)
               if m not in OPTIONAL_METRICS or any(r.stats[m][2] > 0 for r in rows if m in r.stats)]
    paths = {"md": out / "table.md", "csv": out / "table.csv", "png": out / "table.png"}

    from gala_exp.eval.rollout import wilson_interval

    pooled = any(r.pooled is not None for r in rows)  # closed-loop rows: the pooled count and its interval
    header = ["Method", "jobs ok", "jobs failed or missing", *(METRIC_LABELS.get(m, m) for m in metrics),
              *(["pooled success [Wilson 95%]"] if pooled else [])]
    note = " Pooled: every episode of a row's ok jobs (seeds) together." if pooled else ""
    lines = [f"# {title}", "", f"Mean ± sample std (ddof = 1) over seeds; (n) = jobs with that metric.{note}", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    intervals = [None if r.pooled is None else wilson_interval(*r.pooled) for r in rows]
    for r, ci in zip(rows, intervals):
        cells = [f"{_fmt(mean)} ± {_fmt(std)} ({n})" for mean, std, n in (r.stats[m] for m in metrics)]
        if pooled:
            if r.pooled is None:
                cells.append("n/a")
            else:
                (k, n), (lo, hi) = r.pooled, ci
                cells.append(f"{k}/{n} = {k / n:.3f} [{lo:.3f}, {hi:.3f}]" if n else "n/a")
        lines.append("| " + " | ".join([r.label, str(r.n_ok), str(len(r.failed)), *cells]) + " |")
    failed = [(r.label, f) for r in rows for f in r.failed]
    if failed:
        lines += ["", "## Failed or missing jobs", ""]
        lines += [f"- {label}: {f.status} `{f.job_dir or ' '.join(f.overrides)}`" + (f" — {f.error}" if f.error else "")
                  for label, f in failed]
    paths["md"].write_text("\n".join(lines) + "\n")

    with paths["csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        pooled_cols = ["pooled_successes", "pooled_episodes", "pooled_wilson95_low", "pooled_wilson95_high"]
        w.writerow(["label", "group", "jobs_ok", "jobs_failed",
                    *[f"{m}_{s}" for m in metrics for s in ("mean", "std", "n")], *(pooled_cols if pooled else [])])
        for r, ci in zip(rows, intervals):
            extra = ([] if not pooled else ["", "", "", ""] if r.pooled is None else [*r.pooled, *ci])
            w.writerow([r.label, " ".join(r.key), r.n_ok, len(r.failed),
                        *[v for m in metrics for v in r.stats[m]], *extra])

    _bar_figure(rows, metrics, title).savefig(paths["png"], dpi=120)
    return paths


#: a probe's constant predictors (``eval.probe.constant_baselines``): ``<prefix><metric>``, drawn on the metric's
#: panel as a dashed line per row instead of a panel of their own
BASELINE_PREFIXES = {"baseline_mean_": ("training mean", "tab:orange"), "baseline_zero_": ("no motion", "tab:red")}


def _baseline_of(metric: str, metrics: Sequence[str]) -> tuple[str, str] | None:
    """(the metric whose baseline ``metric`` is, its prefix) when that metric has a panel too, else None."""
    for prefix in BASELINE_PREFIXES:
        if metric.startswith(prefix) and metric[len(prefix):] in metrics:
            return metric[len(prefix):], prefix
    return None


def _bar_figure(rows: Sequence[Row], metrics: Sequence[str], title: str):
    """table.png's figure: a panel per metric, a bar per row (its mean), the sample std where n >= 2; a metric's
    constant baselines (:data:`BASELINE_PREFIXES`) as dashed lines over each row's bar."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    panels = [m for m in metrics if _baseline_of(m, metrics) is None]
    fig = Figure(figsize=(max(4.0, 3.2 * len(panels)), 3.6), layout="constrained")
    axes = fig.subplots(1, max(1, len(panels)), squeeze=False)[0]
    x = list(range(len(rows)))
    for ax, m in zip(axes, panels):
        means = [r.stats[m][0] for r in rows]
        ax.bar(x, [0.0 if math.isnan(v) else v for v in means], color="tab:blue")
        # the sample std only where there is one (n >= 2): a zero-length bar would read as no spread; a row
        # without the metric says so instead of standing at 0; every bar says how many jobs it averages
        spread = [i for i, r in enumerate(rows) if r.stats[m][2] >= 2 and not math.isnan(r.stats[m][1])]
        if spread:
            ax.errorbar(spread, [means[i] for i in spread], yerr=[rows[i].stats[m][1] for i in spread], fmt="none",
                        ecolor="black", capsize=4)
        for i, r in enumerate(rows):  # at the bar's foot, inside it: clear of the error bars
            missing = math.isnan(means[i])
            ax.annotate("n/a" if missing else f"n={r.stats[m][2]}", (i, 0.0), xytext=(0, 3), textcoords="offset points",
                        ha="center", va="bottom", fontsize=7, color="dimgray" if missing else "white")
        lines = [(b, BASELINE_PREFIXES[o[1]]) for b in metrics if (o := _baseline_of(b, metrics)) and o[0] == m]
        for b, (label, colour) in lines:
            for i, r in enumerate(rows):
                if not math.isnan(r.stats[b][0]):
                    ax.hlines(r.stats[b][0], i - 0.42, i + 0.42, colors=colour, linestyles="--", linewidth=1.5,
                              label=label if i == 0 else None)
        if lines:
            ax.set_ylim(top=ax.get_ylim()[1] * 1.25)  # headroom: the legend above the bars, clear of their counts
            ax.legend(fontsize=7, loc="upper left", ncol=2, framealpha=0.85)
        ax.set_xticks(x, [r.label for r in rows], rotation=30, ha="right", fontsize=8)
        # wrapped: a long label ("gripper opening error (normalised, [0, 1])") ran past its panel and was clipped
        ax.set_title(textwrap.fill(METRIC_LABELS.get(m, m), 30), fontsize=10)
    fig.suptitle(title, fontsize=10)
    return fig


# ---------------------------------------------------------------------------------------------------- simulation
def robocasa_table(run_dirs: Sequence[str | Path], out_dir: str | Path | None = None, *,
                   labels: Sequence[str] | None = None) -> dict[str, Path]:
    """App. C's table: one row per RoboCasa GR-1 tabletop task (the 24, in the reference's order), one column per
    closed-loop run (success rate, n, Wilson 95% interval from its ``per_task.csv``) and GR00T N1.6's published
    rate; the last row is the unweighted mean over tasks (over the tasks a run has, with their count).

    Writes ``robocasa_table.md`` and ``robocasa_table.csv`` in ``out_dir`` (default: the first run dir).
    """
    from gala_exp.eval.rollout import short_name
    from gala_exp.eval.robocasa import ROBOCASA_TASKS

    runs = [Path(d) for d in run_dirs]
    labels = list(labels or [r.name for r in runs])
    per_run: list[dict[str, dict[str, str]]] = []
    for r in runs:
        path = r / "per_task.csv"
        if not path.exists():
            raise FileNotFoundError(f"{path} not found: is {r} a closed-loop run directory (protocol.evaluate)?")
        with path.open() as fh:
            per_run.append({row["task"]: row for row in csv.DictReader(fh)})
    out = Path(out_dir or runs[0])
    out.mkdir(parents=True, exist_ok=True)
    head = ["task", "group", *labels, "GR00T N1.6 (published; 8 action steps)"]
    lines = ["# RoboCasa GR-1 tabletop: closed-loop success per task", "",
             "Ours: success rate (n) [Wilson 95%]; published: GR00T N1.6 (tests/artifacts/reference). Mean: unweighted over "
             "tasks (App. C).", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    rows = []
    for task, group, published in ROBOCASA_TASKS:
        cells, csv_row = [short_name(task), group], [task, group]
        for run in per_run:
            row = run.get(task)
            if row is None or int(row["n"]) == 0:
                cells.append("")
                csv_row += ["", "", "", ""]
                continue
            rate, lo, hi = float(row["success_rate"]), float(row["wilson95_low"]), float(row["wilson95_high"])
            cells.append(f"{rate:.3f} ({row['n']}) [{lo:.2f}, {hi:.2f}]")
            csv_row += [rate, int(row["n"]), lo, hi]
        cells.append(f"{published:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
        rows.append([*csv_row, published])
    means = []
    for run in per_run:
        rates = [float(run[t]["success_rate"]) for t, _, _ in ROBOCASA_TASKS if t in run and int(run[t]["n"]) > 0]
        means.append(f"**{statistics.fmean(rates):.3f}** ({len(rates)} tasks)" if rates else "")
    published_mean = statistics.fmean(p for _, _, p in ROBOCASA_TASKS)
    lines.append("| " + " | ".join(["**mean**", "", *means, f"**{published_mean:.3f}** (24 tasks)"]) + " |")
    unknown = sorted({t for run in per_run for t in run} - {t for t, _, _ in ROBOCASA_TASKS})
    if unknown:
        lines += ["", f"Not RoboCasa GR-1 tabletop tasks (left out): {', '.join(unknown)}"]
    paths = {"md": out / "robocasa_table.md", "csv": out / "robocasa_table.csv"}
    paths["md"].write_text("\n".join(lines) + "\n")
    with paths["csv"].open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["task", "group", *[f"{lab}_{k}" for lab in labels for k in ("success_rate", "n", "wilson95_low",
                                                                                 "wilson95_high")],
                    "gr00t_n1.6_published"])
        w.writerows(rows)
    return paths


# ---------------------------------------------------------------------------------------------------- hooks
try:
    from hydra.experimental.callback import Callback as _HydraCallback
except ImportError:  # pragma: no cover - hydra is a dependency
    _HydraCallback = object


class TableCallback(_HydraCallback):
    """Hydra callback: after every job of a multirun, the table of the jobs finished so far (a partial table of a
    sweep that is killed, stopped or still running); when the multirun ends, the whole table. Both in the sweep
    directory (or ``out_dir``).

    ``hydra.callbacks.<name>: {_target_: gala_exp.eval.tables.TableCallback, metrics: [...], ignore: [seed]}``.
    """

    def __init__(self, metrics: Sequence[str] | None = None, group_by: Sequence[str] | None = None,
                 ignore: Sequence[str] = ("seed",), out_dir: str | None = None) -> None:
        self.metrics = list(metrics) if metrics is not None else None
        self.group_by = list(group_by) if group_by is not None else None
        self.ignore = list(ignore)
        self.out_dir = out_dir

    def _write(self, config) -> Path:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        rows = aggregate(collect(sweep_dir), self.group_by, ignore=self.ignore, metrics=self.metrics)
        return write_table(rows, self.out_dir or sweep_dir, title=str(config.get("task_name") or "sweep"))["md"]

    def on_job_end(self, config, job_return: Any = None, **kwargs: Any) -> None:
        if not str(config.hydra.get("mode", "")).endswith("MULTIRUN"):
            return  # a single run has no sweep to tabulate
        try:
            log.info("sweep table so far: %s", self._write(config))
        except Exception as exc:  # noqa: BLE001 - a partial table must never fail the job that just finished
            log.warning("sweep table so far not written: %s: %s", type(exc).__name__, exc)

    def on_multirun_end(self, config, **kwargs: Any) -> None:
        log.info("sweep table: %s", self._write(config))


def sweep_table_settings(sweep_dir: str | Path) -> dict[str, Any]:
    """The table the sweep's own :class:`TableCallback` writes — its metrics, group_by, ignore and title (the
    task name) — from the sweep's ``multirun.yaml``; {} when it names none (an older sweep, another callback)."""
    from omegaconf import OmegaConf

    path = Path(sweep_dir) / "multirun.yaml"
    if not path.is_file():
        return {}
    cfg = OmegaConf.load(path)
    callbacks = OmegaConf.select(cfg, "hydra.callbacks") or {}
    for node in callbacks.values():
        if str(node.get("_target_", "")).endswith("tables.TableCallback"):
            out = {k: list(node[k]) for k in ("metrics", "group_by", "ignore") if node.get(k) is not None}
            if cfg.get("task_name"):
                out["title"] = str(cfg.task_name)
            return out
    return {}


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m gala_exp.eval.tables", description=__doc__.split("\n")[0])
    p.add_argument("sweep_dir", nargs="+", help="Hydra sweep directories (one subdirectory per job; several: one "
                                                "table); with --robocasa, closed-loop run directories")
    p.add_argument("--robocasa", action="store_true", help="App. C's per-task table of closed-loop runs beside "
                                                           "GR00T N1.6's published success rates")
    p.add_argument("--out", default=None, help="where table.md/csv/png go (default: the sweep directory)")
    p.add_argument("--metrics", nargs="*", default=None, help="metrics to tabulate (default: the sweep's own table's, "
                                                              "from its multirun.yaml; else all numeric ones)")
    p.add_argument("--group-by", nargs="*", default=None, help="override keys defining a row (default: the sweep's "
                                                                "own; else all overrides minus --ignore)")
    p.add_argument("--ignore", nargs="*", default=None, help="override keys averaged over (default: the sweep's own; "
                                                             "else seed)")
    args = p.parse_args(argv)
    if args.robocasa:
        paths = robocasa_table(args.sweep_dir, args.out)
        print(paths["md"].read_text())
        print(f"wrote {', '.join(str(p) for p in paths.values())}")
        return 0
    # several sweeps make one table (App. C's multi-embodiment rows beside the GR-1-only ones): their jobs' overrides
    # (experiment=...) keep the rows apart
    records = [r for d in args.sweep_dir for r in collect(d)]
    first = Path(args.sweep_dir[0])
    own = sweep_table_settings(first)  # the table the sweep itself writes, unless told otherwise
    rows = aggregate(records, args.group_by if args.group_by is not None else own.get("group_by"),
                     ignore=args.ignore if args.ignore is not None else own.get("ignore", ["seed"]),
                     metrics=args.metrics if args.metrics is not None else own.get("metrics"))
    title = (own.get("title", first.name) if len(args.sweep_dir) == 1
             else " + ".join(Path(d).parent.name or d for d in args.sweep_dir))
    paths = write_table(rows, args.out or first, title=title)
    print(paths["md"].read_text())
    bad = sum(r.status != "ok" for r in records)
    print(f"{len(records)} jobs, {bad} failed or missing; wrote {', '.join(str(p) for p in paths.values())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
