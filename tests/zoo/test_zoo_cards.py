"""Every card in the repository's zoo/ verifies its hash and loads strictly; slow: its metrics reproduce.

`EXPECTED_CARDS` lists the entries the repository must ship, so an empty or half-published zoo cannot pass
unnoticed: fill it in when the entries are published (`python run.py experiment=zoo_publish model=<arch>`, one
command per entry in zoo/README.md).
"""

from __future__ import annotations

import math

import pytest

from gala_testing import REPO, compose_config
from gala_exp import tasks, zoo
from gala_exp.models import methods

REPO_ZOO = REPO / "zoo"
#: The entries the repository ships (zoo/README.md: one rebuild command each).
EXPECTED_CARDS: tuple[str, ...] = ("gala.mini", "gala_wo_pc.mini", "metis.mini", "native_kinematics.mini",
                                   "opfa.mini", "gala.sim", "gala_wo_pc.sim", "opfa.sim", "metis.sim",
                                   "native_kinematics.sim", "gala_vla.mini")
CARDS = zoo.list(zoo_dir=REPO_ZOO)
NO_CARDS = "no cards published yet (zoo/ is empty; publish with `python run.py experiment=zoo_publish model=<arch>`)"
#: (rel_tol, abs_tol) per evaluator for re-measured card metrics. recon is a deterministic pass (fixed batch order,
#: seeded draws), so only float summation order may differ; the probe trains an MLP, so it gets 5%.
#: vla_offline is deterministic too (seeded noise, fixed order) but reads the demonstrations' decoded video, which
#: differs across machines by about 1% (the fingerprint, on stored inputs, is the tight check).
TOLERANCE = {"recon": (1e-3, 1e-6), "motion_probe": (5e-2, 1e-4), "vla_offline": (5e-2, 1e-3)}


def _cards():
    return CARDS or [pytest.param(None, marks=pytest.mark.skip(reason=NO_CARDS))]


def test_expected_cards_are_published():
    missing = sorted(set(EXPECTED_CARDS) - set(CARDS))
    assert not missing, f"zoo entries {missing} are expected (EXPECTED_CARDS) but have no card in {REPO_ZOO}"
    if not CARDS:
        pytest.skip(NO_CARDS)


@pytest.mark.parametrize("name", _cards())
def test_card_verifies_and_loads_strictly(name, monkeypatch):
    monkeypatch.delenv("GALA_ZOO", raising=False)
    card = zoo.card(name, zoo_dir=REPO_ZOO)
    assert zoo.verify(name, zoo_dir=REPO_ZOO).stat().st_size == card.weights.size
    model = zoo.load(name, zoo_dir=REPO_ZOO)
    assert not model.training
    if card.arch in methods.names():  # the stage-1 entries: the arch names the geometry variant it must have
        assert model.geometry.name == methods.get(card.arch).geometry
    assert card.metrics, f"{name} records no metrics"


def _reproduce(name: str, evaluator: str, overrides, tmp_path):
    cfg = compose_config(["experiment=eval", f"zoo={name}", f"evaluator={evaluator}", *overrides], tmp_path=tmp_path)
    return tasks.main(cfg)


def _compare(card: zoo.Card, evaluator: str, measured: dict) -> list[str]:
    rel, abs_ = TOLERANCE[evaluator]
    bad = []
    for m in card.metrics:
        if m.evaluator != evaluator:
            continue
        got = measured.get(m.name)
        if got is None or not math.isclose(got, m.value, rel_tol=rel, abs_tol=abs_):
            bad.append(f"{m.name}: card {m.value!r}, measured {got!r}")
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("name", _cards())
def test_card_metrics_reproduce(name, tmp_path, monkeypatch):
    """Re-run every evaluator a card's metrics came from, on the data the card names, with its seed."""
    monkeypatch.delenv("GALA_ZOO", raising=False)
    card = zoo.card(name, zoo_dir=REPO_ZOO)
    if card.data["dataset"] in ("sim_demos", "mini_sim") and not (REPO / "data" / "sim_demos").is_dir():
        # a failure, not a skip: a skipped re-measurement would leave the card's numbers unchecked in every run
        pytest.fail(f"{name} was trained on (or with) the embedded demonstrations and {REPO / 'data' / 'sim_demos'} does not "
                    "exist: build them first with `python run.py experiment=make_sim_demos` (~11 min), then rerun")
    problems = []
    for evaluator in sorted({m.evaluator for m in card.metrics}):
        assert evaluator in TOLERANCE, f"{name}: no stated tolerance for evaluator {evaluator!r}"
        seed = next(m.seeds[0] for m in card.metrics if m.evaluator == evaluator)
        overrides = [f"data={card.data['dataset']}", *card.data.get("overrides", ()), f"seed={seed}"]
        measured = _reproduce(name, evaluator, overrides, tmp_path / evaluator)
        problems += [f"[{evaluator}] {p}" for p in _compare(card, evaluator, measured)]
    assert not problems, f"{name}: metrics do not reproduce within {TOLERANCE}:\n" + "\n".join(problems)


@pytest.mark.slow
def test_publish_command_then_eval_reproduces(tmp_path, monkeypatch):
    """The documented rebuild command, end to end on the mini corpus with a tiny budget, into a scratch zoo; then
    `experiment=eval` on the published entry measures the same numbers."""
    zdir = tmp_path / "zoo"
    monkeypatch.setenv("GALA_ZOO", str(zdir))
    budget = ["trainer.max_steps=3", "trainer.max_epochs=-1", "trainer.limit_val_batches=2",
              "evaluator.limit_batches=2"]
    cfg = compose_config(["experiment=zoo_publish", "model=gala", "publish.arch=gala", "publish.dataset=mini",
                          f"publish.zoo_dir={zdir}", *budget], tmp_path=tmp_path / "publish")
    published = tasks.main(cfg)
    card = zoo.card("gala.mini", zoo_dir=zdir)
    assert card.data["steps"] == 3 and card.metric("chamfer_pred").value == pytest.approx(published["chamfer_pred"])
    measured = _reproduce("gala.mini", "recon", ["evaluator.limit_batches=2"], tmp_path / "eval")
    assert not _compare(card, "recon", measured)


@pytest.mark.slow
def test_motion_probe_eval_straight_from_the_zoo(tmp_path, monkeypatch):
    """`python run.py experiment=eval zoo=metis.mini evaluator=motion_probe` on the mini corpus (a short probe)."""
    monkeypatch.delenv("GALA_ZOO", raising=False)
    if "metis.mini" not in CARDS:
        pytest.skip(NO_CARDS)
    measured = _reproduce("metis.mini", "motion_probe", ["data=mini", "probe.max_epochs=2"], tmp_path)
    for key in ("pos_err_m", "rot_err_deg", "finger_err_rad"):
        assert math.isfinite(measured[key]) and measured[key] > 0, (key, measured)
    assert measured["n_test"] > 0 and measured["epochs"] <= 2
