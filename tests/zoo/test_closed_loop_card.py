"""A zoo card's closed-loop record (``publish.closed_loop``): the success per task of an evaluation of the published
checkpoint, as the evaluator itself wrote it, with n, the Wilson interval and the evaluation seed, refused for any
other checkpoint or an unfinished evaluation."""

from __future__ import annotations

import json

import pytest
import yaml
from omegaconf import OmegaConf

from gala_testing import REPO
from gala_exp.eval.rollout import summarize, wilson_interval, write_outputs
from gala_exp.tasks.publish import closed_loop_metrics
from gala_exp.zoo.card import Card

TASKS = ["gala_sim/PnPCanFromPlateToBin", "gala_sim/PnPCanToBoxClose"]


def _evaluation(tmp_path, ckpt, wins):
    """An evaluation directory as experiment=eval evaluator=sim_mini writes it (the evaluator's own summary and
    writer), with ``wins[task]`` successes out of 5 episodes per task."""
    out = tmp_path / "eval"
    (out / "sim").mkdir(parents=True)
    (out / ".hydra").mkdir()
    records = [{"task": t, "episode": e, "success": e < wins[t], "error": None, "instruction": "x"}
               for t in TASKS for e in range(5)]
    write_outputs(summarize(records, TASKS), out / "sim",
                  protocol={"seed": 42, "max_steps": 720, "action_steps": 16, "episodes": 5})
    OmegaConf.save(OmegaConf.create({"ckpt_path": str(ckpt)}), out / ".hydra" / "config.yaml")
    return out


def test_the_card_records_the_evaluations_success_per_task_with_its_interval(tmp_path):
    ckpt = tmp_path / "last.ckpt"
    ckpt.write_bytes(b"weights")
    out = _evaluation(tmp_path, ckpt, {TASKS[0]: 4, TASKS[1]: 1})
    ms = {m["name"]: m for m in closed_loop_metrics(out, str(ckpt), seeds=[42])}
    assert ms["closed_loop/success"]["value"] == pytest.approx((4 / 5 + 1 / 5) / 2)
    assert "5/10 episodes" in ms["closed_loop/success"]["protocol"]
    lo, hi = wilson_interval(4, 5)
    plate = ms["closed_loop/success/PnPCanFromPlateToBin"]
    assert plate["value"] == pytest.approx(0.8) and f"4/5, Wilson 95% [{lo:.3f}, {hi:.3f}]" in plate["protocol"]
    assert "5 episodes per task, 720 steps, 16 actions per query, evaluation seed 42" in plate["protocol"]
    assert ms["closed_loop/success/PnPCanToBoxClose"]["value"] == pytest.approx(0.2)
    # the entries are valid card metrics: the card parser takes them on the shipped stage-2 card
    raw = yaml.safe_load((REPO / "zoo" / "gala_vla.mini.yaml").read_text())
    raw["metrics"] = [m for m in raw["metrics"] if not m["name"].startswith("closed_loop/")] + list(ms.values())
    card = Card.from_dict(raw, stem="gala_vla.mini")
    assert card.metric("closed_loop/success").value == pytest.approx(0.5)
    assert card.metric("closed_loop/success/PnPCanToBoxClose").split == "closed_loop"


def test_the_closed_loop_record_refuses_another_checkpoint_or_an_unfinished_evaluation(tmp_path):
    ckpt, other = tmp_path / "last.ckpt", tmp_path / "other.ckpt"
    ckpt.write_bytes(b"weights")
    other.write_bytes(b"other weights")
    out = _evaluation(tmp_path, other, {TASKS[0]: 4, TASKS[1]: 1})
    with pytest.raises(ValueError, match="not of the published checkpoint"):
        closed_loop_metrics(out, str(ckpt), seeds=[42])
    record = json.loads((out / "sim" / "metrics.json").read_text())
    record["status"] = "running"
    (out / "sim" / "metrics.json").write_text(json.dumps(record))
    with pytest.raises(ValueError, match="not a finished evaluation"):
        closed_loop_metrics(out, str(other), seeds=[42])
    with pytest.raises(FileNotFoundError):
        closed_loop_metrics(tmp_path / "nowhere", str(ckpt), seeds=[42])


def test_the_closed_loop_record_refuses_an_evaluation_that_sampled_otherwise(tmp_path):
    """The card's success must be the published model's: an evaluation from x_0 = noise is not a record of a model
    whose head samples from x_0 = 0 (its eval_config.json says how it sampled; an older one without the key
    sampled from noise)."""
    ckpt = tmp_path / "last.ckpt"
    ckpt.write_bytes(b"weights")
    out = _evaluation(tmp_path, ckpt, {TASKS[0]: 4, TASKS[1]: 1})
    config = out / "sim" / "eval_config.json"
    zero = {"noise_scale": 0.0, "num_steps": 4}
    config.write_text(json.dumps({"policy": {"noise_scale": 0.0, "num_steps": None}}))
    ms = {m["name"]: m for m in closed_loop_metrics(out, str(ckpt), seeds=[42], sampling=zero)}
    assert "x_0 = 0 x noise, 4 Euler steps" in ms["closed_loop/success"]["protocol"]
    with pytest.raises(ValueError, match="sampled with"):
        closed_loop_metrics(out, str(ckpt), seeds=[42], sampling={"noise_scale": 1.0, "num_steps": 4})
    config.write_text(json.dumps({"policy": {}}))  # recorded before the scale existed: from noise
    with pytest.raises(ValueError, match="sampled with"):
        closed_loop_metrics(out, str(ckpt), seeds=[42], sampling=zero)
    config.write_text(json.dumps({"policy": {"noise_scale": 0.0, "num_steps": 8}}))
    with pytest.raises(ValueError, match="sampled with"):
        closed_loop_metrics(out, str(ckpt), seeds=[42], sampling=zero)
