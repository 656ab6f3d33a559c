"""App. C's jobs resume (gala_exp.tasks.stage2_sim): a re-run job returns its earlier result only when it finished
and was computed from the same inputs — the resolved configs' digests without the keys that change only speed or
side outputs, the seed, and the weights digest of every zoo entry the model loads — and trains otherwise."""

from __future__ import annotations

import json

import pytest

from gala_testing import compose_config
from gala_exp.tasks import stage2_sim


def _cfg(tmp_path, *extra):
    return compose_config(["experiment=app_c", "model/tokenizer=opfa", *extra], tmp_path=tmp_path)


def test_job_inputs_change_with_what_the_figures_depend_on_only(tmp_path, monkeypatch):
    base = stage2_sim.job_inputs(_cfg(tmp_path))
    assert set(base["zoo"]) == {"opfa.mini", "gala_wo_pc.mini"}  # OPFA's codes and its visual partner's
    # speed and side outputs: the same inputs
    assert stage2_sim.job_inputs(_cfg(tmp_path, "evaluator.workers=0", "evaluator.videos_per_task=3",
                                      "data.num_workers=0")) == base
    # what the figures depend on: other inputs, in the key that changed
    for override, key in (("seed=43", "seed"), ("data.batch_size=4", "data"), ("trainer.max_steps=7", "trainer"),
                          ("evaluator.episodes=2", "evaluator"), ("model/tokenizer=metis", "model")):
        other = stage2_sim.job_inputs(_cfg(tmp_path, override))
        assert other[key] != base[key], override
    # a stage-1 entry republished under the same name
    import dataclasses

    from gala_exp import zoo

    real = zoo.card

    def republished(name, **kw):
        c = real(name, **kw)
        if name == "opfa.mini":
            c = dataclasses.replace(c, weights=dataclasses.replace(c.weights, sha256="0" * 64))
        return c

    monkeypatch.setattr(zoo, "card", republished)
    assert stage2_sim.job_inputs(_cfg(tmp_path))["zoo"]["opfa.mini"] == "0" * 64


def test_a_finished_job_of_the_same_inputs_is_returned_without_training(tmp_path, monkeypatch):
    cfg = _cfg(tmp_path)
    out = tmp_path / "out"
    out.mkdir(parents=True, exist_ok=True)
    record = {"status": "ok", "metrics": {"success_rate_mean": 0.25}, "checkpoint": "ckpt/last.ckpt"}
    (out / "metrics.json").write_text(json.dumps(record))

    class Trained(Exception):
        pass

    def fit(_cfg):
        raise Trained

    monkeypatch.setattr(stage2_sim.fit_task, "fit", fit)
    with pytest.raises(Trained):  # a result whose inputs were never recorded: trained again
        stage2_sim.run(cfg)
    (out / stage2_sim.INPUTS_FILE).write_text(json.dumps(stage2_sim.job_inputs(cfg)))
    assert stage2_sim.run(cfg) == ({"success_rate_mean": 0.25}, "ckpt/last.ckpt")
    with pytest.raises(Trained):  # rerun=true forces the work
        stage2_sim.run(_cfg(tmp_path, "rerun=true"))
    with pytest.raises(Trained):  # another seed's inputs: trained again
        stage2_sim.run(_cfg(tmp_path, "seed=43"))
    (out / "metrics.json").write_text(json.dumps({**record, "status": "failed"}))
    with pytest.raises(Trained):  # a failed job: trained again
        stage2_sim.run(cfg)


def test_a_reused_jobs_record_keeps_the_run_that_computed_it(tmp_path, monkeypatch):
    """Found done by a later sweep, a job's metrics.json is rewritten with the code version and the seconds of
    the run that computed it (not the 0.1 s and the commit of the run that found it), and a job computed anew
    records its own."""
    from gala_exp import tasks

    cfg = _cfg(tmp_path)
    out = tmp_path / "out"
    out.mkdir(parents=True, exist_ok=True)
    record = {"status": "ok", "metrics": {"success_rate_mean": 0.25}, "checkpoint": "ckpt/last.ckpt",
              "git_sha": "0123abc", "seconds": 5079.6}
    (out / "metrics.json").write_text(json.dumps(record))
    (out / stage2_sim.INPUTS_FILE).write_text(json.dumps(stage2_sim.job_inputs(cfg)))
    monkeypatch.setattr(tasks, "git_sha", lambda *a, **k: "fedcba9")
    assert tasks.main(cfg) == {"success_rate_mean": 0.25}
    got = json.loads((out / "metrics.json").read_text())
    assert (got["git_sha"], got["seconds"], got["metrics"]) == ("0123abc", 5079.6, {"success_rate_mean": 0.25})

    def fit(_cfg):  # computed anew: its own version
        raise RuntimeError("trained")

    monkeypatch.setattr(stage2_sim.fit_task, "fit", fit)
    with pytest.raises(RuntimeError, match="trained"):
        tasks.main(_cfg(tmp_path, "rerun=true"))
    got = json.loads((out / "metrics.json").read_text())
    assert got["status"] == "failed" and got["git_sha"] == "fedcba9"


def test_a_multiruns_later_job_records_the_commit_its_process_started_from(tmp_path, monkeypatch):
    """Jobs of one process (a Hydra multirun) run the code it imported first: a checkout that moved between jobs
    is recorded as ``<first commit>-moved``, not as the new HEAD, and an unmoved one as itself."""
    from gala_exp import tasks

    def fit(_cfg):
        raise RuntimeError("trained")

    monkeypatch.setattr(stage2_sim.fit_task, "fit", fit)
    out = tmp_path / "out"
    heads = iter(["aaa111", "aaa111", "bbb222"])
    monkeypatch.setattr(tasks, "git_sha", lambda *a, **k: next(heads))
    for want in ("aaa111", "aaa111", "aaa111-moved"):
        with pytest.raises(RuntimeError, match="trained"):
            tasks.main(_cfg(tmp_path))
        assert json.loads((out / "metrics.json").read_text())["git_sha"] == want
