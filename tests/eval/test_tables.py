"""Sweep tables (docs/design.md §13) from hand-written metrics.json files: mean, ddof=1 std, n, failed and missing jobs."""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from gala_exp.eval import tables
from gala_exp.eval.tables import TableCallback, aggregate, collect, write_table
from gala_exp.models import methods

COMMON = ["experiment=probe_table", "probe.checkpoints.gala=/ckpt/g.ckpt"]


def _job(sweep: Path, name: str, method: str, seed: int, *, status="ok", metrics=None, write_metrics=True,
         error=None):
    d = sweep / name
    (d / ".hydra").mkdir(parents=True)
    overrides = [f"probe.method={method}", f"seed={seed}", *COMMON]
    OmegaConf.save(OmegaConf.create(overrides), d / ".hydra" / "overrides.yaml")
    if write_metrics:
        rec = {"status": status, "metrics": metrics or {}, "seed": seed, "overrides": overrides}
        if error:
            rec["error"] = error
        (d / "metrics.json").write_text(json.dumps(rec))
    return d


GALA = {42: (0.010, 5.0, 0.20), 43: (0.012, 6.5, 0.22), 44: (0.017, 5.5, 0.19)}
METIS = {42: (0.020, 9.0, 0.30), 43: (0.026, 8.0, "nan")}


@pytest.fixture
def sweep(tmp_path):
    s = tmp_path / "sweep"
    for seed, (p, r, f) in GALA.items():
        _job(s, f"gala_seed{seed}", "gala", seed,
             metrics={"pos_err_m": p, "rot_err_deg": r, "finger_err_rad": f, "n_test": 100, "resumed": False})
    for seed, (p, r, f) in METIS.items():
        _job(s, f"metis_seed{seed}", "metis", seed, metrics={"pos_err_m": p, "rot_err_deg": r, "finger_err_rad": f})
    _job(s, "metis_seed44", "metis", 44, status="failed", error="RuntimeError: boom")
    _job(s, "opfa_seed42", "opfa", 42, metrics={"pos_err_m": 0.05, "rot_err_deg": 12.0, "finger_err_rad": 0.4})
    _job(s, "opfa_seed43", "opfa", 43, write_metrics=False)  # killed before it wrote anything
    (s / ".submitit").mkdir()  # launcher bookkeeping is not a job
    # the sweep also asked for native_kinematics seed 42, which never got a directory
    OmegaConf.save(OmegaConf.create({"hydra": {
        "sweeper": {"params": {"probe.method": "gala,metis,opfa,native_kinematics", "seed": "42,43,44"}},
        "overrides": {"task": COMMON}}}), s / "multirun.yaml")
    return s


def test_collect_lists_failed_and_missing_jobs(sweep):
    records = collect(sweep)
    by = {(r.status, next(o for o in r.overrides if o.startswith("probe.method")),
           next(o for o in r.overrides if o.startswith("seed"))) for r in records}
    assert ("failed", "probe.method=metis", "seed=44") in by
    assert ("failed", "probe.method=opfa", "seed=43") in by       # directory without metrics.json
    assert ("missing", "probe.method=opfa", "seed=44") in by      # launched, no directory
    assert ("missing", "probe.method=native_kinematics", "seed=42") in by
    assert len(records) == 12  # the sweep's 4 x 3 jobs, none dropped
    assert sum(r.status == "ok" for r in records) == 6
    failed = next(r for r in records if r.status == "failed" and "seed=44" in r.overrides)
    assert "boom" in failed.error


def test_aggregate_mean_sample_std_and_n(sweep):
    rows = aggregate(collect(sweep), metrics=["pos_err_m", "rot_err_deg", "finger_err_rad"])
    assert [r.label for r in rows] == ["GALA", "OPFA", "METIS", "Native Kinematics"]  # the paper's order
    gala = rows[0]
    for i, m in enumerate(["pos_err_m", "rot_err_deg", "finger_err_rad"]):
        values = [GALA[s][i] for s in (42, 43, 44)]
        mean, std, n = gala.stats[m]
        assert mean == pytest.approx(statistics.fmean(values)) and n == 3
        assert std == pytest.approx(statistics.stdev(values))  # ddof = 1
    metis = rows[2]
    assert metis.n_ok == 2 and len(metis.failed) == 1
    assert metis.stats["pos_err_m"][1] == pytest.approx(statistics.stdev([0.020, 0.026]))
    assert math.isnan(metis.stats["finger_err_rad"][0])  # a non-finite metric stays visible as NaN
    opfa = rows[1]
    mean, std, n = opfa.stats["rot_err_deg"]
    assert (mean, n) == (12.0, 1) and math.isnan(std)  # n = 1: no std, no crash
    assert {f.status for f in opfa.failed} == {"failed", "missing"}
    nk = rows[3]
    assert nk.n_ok == 0 and nk.stats["pos_err_m"][2] == 0 and len(nk.failed) == 3


def test_default_metrics_are_the_numeric_ones_and_group_by_keys(sweep):
    rows = aggregate(collect(sweep))
    assert list(rows[0].stats) == ["pos_err_m", "rot_err_deg", "finger_err_rad", "n_test"]  # not the bool
    only = aggregate(collect(sweep), group_by=["probe.method"], metrics=["pos_err_m"])
    assert [r.key for r in only][:1] == [("probe.method=gala",)]


def test_write_table_files(sweep, tmp_path):
    rows = aggregate(collect(sweep), metrics=["pos_err_m", "rot_err_deg", "finger_err_rad"])
    paths = write_table(rows, tmp_path / "out", title="probe")
    md = paths["md"].read_text()
    assert "| GALA | 3 | 0 |" in md and "n/a" in md and "Failed or missing jobs" in md and "boom" in md
    with paths["csv"].open() as fh:
        table = list(csv.DictReader(fh))
    assert [r["label"] for r in table] == ["GALA", "OPFA", "METIS", "Native Kinematics"]
    assert float(table[0]["rot_err_deg_std"]) == pytest.approx(statistics.stdev([5.0, 6.5, 5.5]))
    assert table[0]["rot_err_deg_n"] == "3" and table[1]["rot_err_deg_std"] == "nan"
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_and_multirun_callback(sweep, tmp_path, capsys):
    assert tables.main([str(sweep), "--metrics", "pos_err_m"]) == 0
    assert "GALA" in capsys.readouterr().out and (sweep / "table.md").exists()
    cb = TableCallback(metrics=["rot_err_deg"], out_dir=str(tmp_path / "cb"))
    cb.on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}, "task_name": "probe_table"}))
    assert "rotation error (deg)" in (tmp_path / "cb" / "table.md").read_text()


def test_the_callback_writes_a_partial_table_after_each_job(tmp_path):
    """After each job, the table of the jobs finished so far: a killed sweep leaves the rows it finished, and a job
    still without its metrics.json is listed as missing with its cells n/a; a sweep dir with nothing readable is
    logged, not raised."""
    sweep = tmp_path / "sweep"
    _job(sweep, "gala_seed42", "gala", 42, metrics={"rot_err_deg": 5.0})
    _job(sweep, "metis_seed42", "metis", 42, write_metrics=False)  # running (or killed): no result yet
    cb = TableCallback(metrics=["rot_err_deg"])
    job_cfg = OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}, "mode": "MULTIRUN"},
                                "task_name": "probe_table"})
    cb.on_job_end(OmegaConf.merge(job_cfg, {"hydra": {"mode": "RUN"}}), None)  # a single run: no table
    assert not (sweep / "table.md").exists()
    cb.on_job_end(job_cfg, None)
    table = (sweep / "table.md").read_text()
    assert "| GALA | 1 | 0 | 5 ± n/a (1) |" in table and "| METIS | 0 | 1 | n/a ± n/a (0) |" in table
    assert "metis_seed42` — no metrics.json (killed, or still running)" in table
    _job(sweep, "metis_seed43", "metis", 43, metrics={"rot_err_deg": 9.0})
    cb.on_job_end(job_cfg, None)
    assert "| METIS | 1 | 1 | 9 ± n/a (1) |" in (sweep / "table.md").read_text()
    cb.on_job_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(tmp_path / "nope")}, "mode": "MULTIRUN"}}),
                  None)  # logged only


def test_plain_sweep_without_method_or_multirun_yaml(tmp_path):
    s = tmp_path / "s"
    for i, (lr, seed, loss) in enumerate([(1, 1, 0.5), (1, 2, 0.7), (2, 1, 0.2)]):
        d = s / str(i)
        d.mkdir(parents=True)
        (d / "metrics.json").write_text(json.dumps(
            {"status": "ok", "metrics": {"loss": loss}, "overrides": [f"lr={lr}", f"seed={seed}"]}))
    rows = aggregate(collect(s))
    assert [r.label for r in rows] == ["lr=1", "lr=2"]
    assert rows[0].stats["loss"] == (pytest.approx(0.6), pytest.approx(statistics.stdev([0.5, 0.7])), 2)
    with pytest.raises(FileNotFoundError):
        collect(tmp_path / "nope")


def test_rows_are_named_and_ordered_by_the_method_registry():
    keys = [(f"probe.method={m}",) for m in reversed(methods.names())]
    labels = tables._labels(keys)
    ordered = sorted(keys, key=lambda k: tables._order(k, labels[k]))
    assert [labels[k] for k in ordered] == [methods.get(m).display for m in methods.names()]
    assert labels[keys[-1]] == "GALA" and methods.names()[0] == "gala"



def test_finger_columns_say_their_unit_and_a_gripper_column_only_when_present(sweep, tmp_path):
    """the finger error is revolute joints only, and says so; the gripper opening error (absent from
    metrics.json when a split has no gripper sample) gets a column only when some job has it."""
    metrics = ["pos_err_m", "rot_err_deg", "finger_err_rad", "gripper_err_opening", "finger_err_m"]
    paths = write_table(aggregate(collect(sweep), metrics=metrics), tmp_path / "dex", title="probe")
    header = paths["md"].read_text().splitlines()[4]
    assert "finger error (rad, revolute joints)" in header and "wrist position error (m)" in header
    assert "gripper" not in header and "prismatic" not in header
    with paths["csv"].open() as fh:
        cols = next(csv.reader(fh))
    assert "finger_err_rad_mean" in cols and not any(c.startswith(("gripper", "finger_err_m")) for c in cols)

    _job(sweep, "gala_seed45", "gala", 45, metrics={"pos_err_m": 0.01, "rot_err_deg": 5.0, "finger_err_rad": 0.2,
                                                    "gripper_err_opening": 0.07})
    rows = aggregate(collect(sweep), metrics=metrics)
    paths = write_table(rows, tmp_path / "mixed", title="probe")
    md = paths["md"].read_text()
    assert "gripper opening error (normalised, [0, 1])" in md.splitlines()[4] and "prismatic" not in md
    gala = next(line for line in md.splitlines() if line.startswith("| GALA |"))
    assert gala.endswith("| 0.07 ± n/a (1) |")  # one job of four has it: n says so
    with paths["csv"].open() as fh:
        table = list(csv.DictReader(fh))
    assert float(table[0]["gripper_err_opening_mean"]) == pytest.approx(0.07)
    assert table[0]["gripper_err_opening_n"] == "1"


def test_app_c_rows_name_tokenizer_choices_by_their_method_and_put_the_no_latent_baseline_last():
    """``model/tokenizer=<method>_<tag>`` (an entry trained on other data, ``gala_wo_pc_sim``) is its method's row;
    ``model/tokenizer=none`` is the VLA without latent actions, after the five methods."""
    choices = ["none", *(f"{m}_sim" for m in reversed(methods.names()))]
    keys = [(f"model/tokenizer={c}",) for c in choices]
    labels = tables._labels(keys)
    ordered = sorted(keys, key=lambda k: tables._order(k, labels[k]))
    assert [labels[k] for k in ordered] == [*(methods.get(m).display for m in methods.names()),
                                            tables.NO_LATENT_LABEL]
    # a value that only looks like a choice is its own label
    assert tables._display("gala_") == "gala_" and tables._display("nonsense_sim") == "nonsense_sim"
    assert tables._method_of("gala_wo_pc") == "gala_wo_pc" and tables._method_of("gala_wo_pc_sim") == "gala_wo_pc"


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's score interval from its definition: the p with |k/n - p| = z sqrt(p(1-p)/n), the roots of a
    quadratic (an independent form of the one in gala_exp.eval.rollout)."""
    a, b, c = 1 + z * z / n, -(2 * k / n + z * z / n), (k / n) ** 2
    d = math.sqrt(b * b - 4 * a * c)
    return (-b - d) / (2 * a), (-b + d) / (2 * a)


def test_closed_loop_rows_pool_their_episodes_into_one_wilson_interval(tmp_path):
    """App. C: per row, the episodes of every seed together, with their Wilson interval (md and csv); a row with a
    job that does not record its counts gets none, rather than an interval over some of its seeds."""
    s = tmp_path / "sweep"
    counts = {"gala_sim": {42: 132, 43: 84, 44: 101}, "none": {42: 40, 43: 57}}
    for choice, per_seed in counts.items():
        for seed, k in per_seed.items():
            d = s / f"{choice}_seed{seed}"
            (d / ".hydra").mkdir(parents=True)
            overrides = [f"model/tokenizer={choice}", f"seed={seed}"]
            OmegaConf.save(OmegaConf.create(overrides), d / ".hydra" / "overrides.yaml")
            metrics = {"success_rate_mean": k / 200, "episodes": 200, "successes": k}
            (d / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": metrics, "overrides": overrides}))
    d = s / "gala_sim_seed44"  # seed 44 measured from a finished run (fit_from), forced (rerun): the same row
    OmegaConf.save(OmegaConf.create(["model/tokenizer=gala_sim", "seed=44", "fit_from=/runs/s44/last.ckpt",
                                     "rerun=true"]), d / ".hydra" / "overrides.yaml")
    rec = json.loads((d / "metrics.json").read_text())
    (d / "metrics.json").write_text(json.dumps({**rec, "overrides": ["model/tokenizer=gala_sim", "seed=44",
                                                                     "fit_from=/runs/s44/last.ckpt", "rerun=true"]}))
    for seed in (42, 43):  # the baseline's jobs resumed from their own last checkpoints (one without its progress
        d = s / f"none_seed{seed}"  # bar): still its row
        over = ["model/tokenizer=none", f"seed={seed}", "ckpt_path=last",
                *(["trainer.enable_progress_bar=false"] if seed == 42 else [])]
        OmegaConf.save(OmegaConf.create(over), d / ".hydra" / "overrides.yaml")
        rec = json.loads((d / "metrics.json").read_text())
        (d / "metrics.json").write_text(json.dumps({**rec, "overrides": over}))
    OmegaConf.save(OmegaConf.create({"hydra": {"sweeper": {"params": {"model/tokenizer": "gala_sim"}},
                                               "overrides": {"task": ["seed=44", "fit_from=/runs/s44/last.ckpt"]}}}),
                   s / "multirun.yaml")  # the last command: that job, which is there
    d = s / "metis_sim_seed42"  # an older job: its rate without the counts
    (d / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(["model/tokenizer=metis_sim", "seed=42"]), d / ".hydra" / "overrides.yaml")
    (d / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": {"success_rate_mean": 0.3}}))
    records = collect(s)
    assert not [r for r in records if r.status == "missing"]
    rows = aggregate(records, metrics=["success_rate_mean"])
    assert [r.label for r in rows] == ["GALA", "METIS", tables.NO_LATENT_LABEL]  # the paper's order, baseline last
    by = {r.label: r for r in rows}
    assert by["GALA"].pooled == (317, 600) and by[tables.NO_LATENT_LABEL].pooled == (97, 400)
    assert by["METIS"].pooled is None
    paths = write_table(rows, tmp_path / "out", title="app_c")
    md = paths["md"].read_text()
    lo, hi = _wilson(317, 600)
    assert f"317/600 = {317 / 600:.3f} [{lo:.3f}, {hi:.3f}]" in md and "pooled success [Wilson 95%]" in md
    with paths["csv"].open() as fh:
        got = {row["label"]: row for row in csv.DictReader(fh)}
    assert got["METIS"]["pooled_successes"] == ""
    for label, (k, n) in (("GALA", (317, 600)), (tables.NO_LATENT_LABEL, (97, 400))):
        row = got[label]
        assert (int(row["pooled_successes"]), int(row["pooled_episodes"])) == (k, n)
        assert float(row["pooled_wilson95_low"]) == pytest.approx(_wilson(k, n)[0], abs=1e-12)
        assert float(row["pooled_wilson95_high"]) == pytest.approx(_wilson(k, n)[1], abs=1e-12)


def test_a_probe_table_has_no_pooled_column(sweep, tmp_path):
    md = write_table(aggregate(collect(sweep)), tmp_path / "out")["md"].read_text()
    assert "pooled" not in md.lower()


def _closed_loop_job(sweep: Path, overrides: list[str], k: int, n: int = 200) -> None:
    d = sweep / "_".join(o.split("=", 1)[1] for o in overrides)
    (d / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create(overrides), d / ".hydra" / "overrides.yaml")
    metrics = {"success_rate_mean": k / n, "episodes": n, "successes": k}
    (d / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": metrics, "overrides": overrides}))


def test_the_cli_puts_several_sweeps_in_one_table_rows_kept_apart_by_their_experiment(tmp_path, capsys):
    """App. C's multi-embodiment rows beside the GR-1-only ones: two sweeps, one table; the same tokenizer in the
    two experiments is two rows, each pooling its own episodes."""
    single, multi = tmp_path / "app_c_sim" / "sweep", tmp_path / "app_c_sim_multi" / "sweep"
    for seed, k in ((42, 132), (43, 84)):
        _closed_loop_job(single, ["experiment=app_c_sim", "model/tokenizer=gala_sim", f"seed={seed}"], k)
    _closed_loop_job(single, ["experiment=app_c_sim", "model/tokenizer=none", "seed=42"], 50)
    _closed_loop_job(multi, ["experiment=app_c_sim_multi", "model/tokenizer=gala_sim", "seed=42"], 150)
    out = tmp_path / "table"
    assert tables.main([str(single), str(multi), "--out", str(out), "--metrics", "success_rate_mean"]) == 0
    with (out / "table.csv").open() as fh:
        got = {row["label"]: row for row in csv.DictReader(fh)}
    assert set(got) == {"GALA (experiment=app_c_sim)", "GALA (experiment=app_c_sim_multi)",
                        f"{tables.NO_LATENT_LABEL} (experiment=app_c_sim)"}
    assert (got["GALA (experiment=app_c_sim)"]["pooled_successes"], got["GALA (experiment=app_c_sim)"]["jobs_ok"]) \
        == ("216", "2")
    assert got["GALA (experiment=app_c_sim_multi)"]["pooled_successes"] == "150"
    assert "app_c_sim + app_c_sim_multi" in (out / "table.md").read_text()


def test_the_cli_alone_writes_the_table_the_sweeps_callback_writes(sweep, tmp_path):
    """``python -m gala_exp.eval.tables <sweep>`` with no options: the metrics, ignore list and title of the
    sweep's own TableCallback (its multirun.yaml), so the table it rewrites is the sweep's; options still win; a
    sweep whose multirun.yaml names no table callback gets every numeric metric."""
    settings = {"_target_": "gala_exp.eval.tables.TableCallback", "metrics": ["rot_err_deg"], "ignore": ["seed"]}
    OmegaConf.save(OmegaConf.create({"task_name": "probe_table", "hydra": {"callbacks": {"t": settings}}}),
                   sweep / "multirun.yaml")
    cb = TableCallback(metrics=["rot_err_deg"], ignore=["seed"], out_dir=str(tmp_path / "cb"))
    cb.on_multirun_end(OmegaConf.create({"hydra": {"sweep": {"dir": str(sweep)}}, "task_name": "probe_table"}))
    assert tables.main([str(sweep), "--out", str(tmp_path / "cli")]) == 0
    assert (tmp_path / "cli" / "table.md").read_text() == (tmp_path / "cb" / "table.md").read_text()
    assert (tmp_path / "cli" / "table.csv").read_text() == (tmp_path / "cb" / "table.csv").read_text()
    assert tables.main([str(sweep), "--out", str(tmp_path / "pos"), "--metrics", "pos_err_m"]) == 0
    assert "position error" in (tmp_path / "pos" / "table.md").read_text().lower()
    assert "rotation error" not in (tmp_path / "pos" / "table.md").read_text().lower()
    OmegaConf.save(OmegaConf.create({"hydra": {"callbacks": {}}}), sweep / "multirun.yaml")
    assert tables.sweep_table_settings(sweep) == {}


def test_the_picture_draws_a_spread_only_where_there_are_two_jobs_and_says_n(tmp_path):
    """table.png: one error bar per row with n >= 2 (its sample std), none for a single job (a zero-length bar
    would read as no spread) nor for a row without the metric (labelled n/a, not a bar at 0)."""
    s = tmp_path / "sweep"
    for choice, seeds in {"gala_sim": (42, 43, 44), "none": (42,)}.items():
        for seed in seeds:
            d = s / f"{choice}_seed{seed}"
            (d / ".hydra").mkdir(parents=True)
            over = [f"model/tokenizer={choice}", f"seed={seed}"]
            OmegaConf.save(OmegaConf.create(over), d / ".hydra" / "overrides.yaml")
            metrics = {"success_rate_mean": 0.5 + 0.1 * (seed - 42)}
            if choice != "none":
                metrics["offline/bridge_accuracy"] = 0.37
            (d / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": metrics, "overrides": over}))
    rows = aggregate(collect(s), metrics=["success_rate_mean", "offline/bridge_accuracy"])
    fig = tables._bar_figure(rows, ["success_rate_mean", "offline/bridge_accuracy"], "app_c")
    success, bridge = fig.axes
    (bars,) = [c for c in success.containers if type(c).__name__ == "ErrorbarContainer"]
    seg = bars.lines[2][0].get_segments()
    assert len(seg) == 1 and seg[0][:, 0].tolist() == [0.0, 0.0]  # GALA's only
    assert seg[0][1, 1] - seg[0][0, 1] == pytest.approx(2 * statistics.stdev([0.5, 0.6, 0.7]))
    assert [t.get_text() for t in success.texts] == ["n=3", "n=1"]
    assert [t.get_text() for t in bridge.texts] == ["n=3", "n/a"]


def test_a_probes_constant_baselines_are_lines_on_their_metrics_panel_not_panels(tmp_path):
    """``baseline_mean_<m>`` / ``baseline_zero_<m>`` beside ``<m>``: no panel of their own in table.png, a dashed
    line over each row's bar at that row's mean baseline instead; the md keeps every column."""
    s = tmp_path / "sweep"
    for method, err in {"gala": 0.4, "gala_wo_pc": 0.5}.items():
        for seed in (42, 43):
            d = s / f"{method}_seed{seed}"
            (d / ".hydra").mkdir(parents=True)
            over = [f"probe.method={method}", f"seed={seed}"]
            OmegaConf.save(OmegaConf.create(over), d / ".hydra" / "overrides.yaml")
            metrics = {"finger_err_rad": err + 0.01 * (seed - 42), "baseline_mean_finger_err_rad": 0.48,
                       "baseline_zero_finger_err_rad": 0.46 if method == "gala" else 0.47}
            (d / "metrics.json").write_text(json.dumps({"status": "ok", "metrics": metrics, "overrides": over}))
    names = ["finger_err_rad", "baseline_mean_finger_err_rad", "baseline_zero_finger_err_rad"]
    rows = aggregate(collect(s), metrics=names)
    fig = tables._bar_figure(rows, names, "probe")
    (ax,) = fig.axes
    dashed = [c for c in ax.collections if type(c).__name__ == "LineCollection" and c.get_linestyle()[0][1]]
    labelled = {c.get_label(): [round(float(seg[0, 1]), 6) for seg in c.get_segments()] for c in dashed
                if not c.get_label().startswith("_")}
    assert labelled == {"training mean": [0.48], "no motion": [0.46]}  # the first row's lines carry the labels
    every = sorted(round(float(seg[0, 1]), 6) for c in dashed for seg in c.get_segments())
    assert every == [0.46, 0.47, 0.48, 0.48]  # one per row and baseline, at that row's value
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["training mean", "no motion"]
    md = tables.write_table(rows, tmp_path / "out", title="probe")["md"].read_text()
    assert "training-mean baseline: finger (rad)" in md and "no-motion baseline: finger (rad)" in md


def test_a_sweep_whose_params_use_the_projects_resolver_lists_its_missing_jobs_by_name(tmp_path):
    """multirun.yaml keeps ``${gala:methods,sim},none`` unresolved (as app_c_sim's sweeper writes it): the expected
    jobs are the registry's methods' tokenizer choices and the baseline, not the interpolation's text."""
    from gala_exp.models import methods

    s = tmp_path / "sweep"
    s.mkdir()
    OmegaConf.save(OmegaConf.create({"hydra": {"sweeper": {"params": {"model/tokenizer": "${gala:methods,sim},none"}},
                                               "overrides": {"task": ["seed=42"]}}}), s / "multirun.yaml")
    jobs = tables.expected_jobs(s)
    want = [f"{m}_sim" for m in methods.names()] + ["none"]
    assert [j[0] for j in jobs] == [f"model/tokenizer={c}" for c in want]
    assert all(j[1] == "seed=42" for j in jobs)
