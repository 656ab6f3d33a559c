"""Zoo fingerprints and data contracts (default run, no corpus: the fingerprint's inputs are stored in zoo/).

Every shipped entry's stored outputs are re-measured from its stored inputs (about a second each); a weight nudged
by 1e-3 fails with the output key named; a tampered fingerprint file fails `verify`; the card's data contract is
the resolved config's, and a data config that differs from it is reported by the eval task.
"""

from __future__ import annotations

import logging
import shutil

import pytest
import torch
from omegaconf import OmegaConf

from gala_testing import REPO, compose_config
from gala_exp import zoo
from gala_exp.tasks import eval as eval_task
from gala_exp.zoo import fingerprint as fp
from gala_exp.tasks.publish import data_contract
from gala_exp.zoo.contract import contract_differences

REPO_ZOO = REPO / "zoo"
CARDS = zoo.list(zoo_dir=REPO_ZOO)
ENTRY = "gala.mini"


def _copy_entry(name: str, dest):
    dest.mkdir(parents=True, exist_ok=True)
    c = zoo.card(name, zoo_dir=REPO_ZOO)
    for f in (f"{name}.yaml", c.weights.file, c.fingerprint.file):
        shutil.copy(REPO_ZOO / f, dest / f)
    return dest


@pytest.mark.parametrize("name", CARDS)
def test_fingerprint_reproduces(name, monkeypatch):
    """The stored inputs through the loaded entry give the stored outputs: code indices and masks exactly, floats
    within the card's rtol/atol (relative to each output's scale; gala_exp.zoo.fingerprint.RTOL)."""
    monkeypatch.delenv("GALA_ZOO", raising=False)
    c = zoo.card(name, zoo_dir=REPO_ZOO)
    assert c.fingerprint is not None, f"{name} has no fingerprint: python -m gala_exp.tasks.publish fingerprint {name}"
    assert c.fingerprint.size < 1_000_000 and c.fingerprint.samples >= 2
    deviations = zoo.check_fingerprint(name, zoo_dir=REPO_ZOO)
    assert deviations and all(rel <= c.fingerprint.rtol for _, rel in deviations.values())


@pytest.mark.parametrize("name", CARDS)
def test_card_records_its_data_contract(name):
    c = zoo.card(name, zoo_dir=REPO_ZOO)
    assert c.card_version == zoo.CARD_VERSION and "contract" in c.data, f"{name}: no data.contract"
    assert c.data["contract"]["corpus"] == c.data["dataset"]


def _nudged(param: str, *, element: bool) -> torch.nn.Module:
    """gala.mini with parameter ``param`` nudged by 1e-3 (its largest-magnitude element, or the whole tensor).

    The element is the largest one, not the first: after the republish the first element of
    point_mlp.0.weight fed a channel whose 1e-3 change no output showed beyond the tolerance (the LayerNorm after
    it and the max pool absorb it), and so is any single input-layer weight; an output layer's weight moves its
    output directly."""
    model = zoo.load(ENTRY, zoo_dir=REPO_ZOO)
    with torch.no_grad():
        p = dict(model.named_parameters())[param]
        if element:
            p.view(-1)[int(p.abs().argmax())] += 1e-3
        else:
            p.add_(1e-3)
    return model


@pytest.mark.parametrize(("param", "element", "key"), [
    ("visual_decoder.head.1.bias", False, "decode/visual"),
    ("geometry.decoder.point_out.1.3.weight", True, "decode/geometric"),  # one weight of the output layer
])
def test_perturbed_weight_fails_the_fingerprint(param, element, key):
    with pytest.raises(fp.FingerprintMismatchError) as err:
        zoo.check_fingerprint(ENTRY, model=_nudged(param, element=element), zoo_dir=REPO_ZOO)
    msg = str(err.value)
    assert ENTRY in msg and f"\n  {key}: " in msg and "largest |deviation|" in msg, msg


def test_a_nudge_the_model_is_invariant_to_passes():
    """The check compares what the model computes, not its bytes (the hash does that): a constant added to a bias
    that feeds a LayerNorm (point_mlp.0 -> point_mlp.1) changes no output, so the fingerprint still matches.
    Invariances like this are why some 1e-3 whole-tensor nudges are invisible to any output check."""
    zoo.check_fingerprint(ENTRY, model=_nudged("point_encoder.point_mlp.0.bias", element=False), zoo_dir=REPO_ZOO)


def test_changed_code_index_names_its_margin():
    _, stored, margins, _ = fp.load_file(zoo.fingerprint_path(ENTRY, zoo_dir=REPO_ZOO).read_bytes())
    key = "codebook/visual_codebook.0/indices"
    measured = dict(stored)
    measured[key] = stored[key].clone()
    measured[key][0, 0] = (measured[key][0, 0] + 1) % 16
    bad = fp.compare(stored, measured, margins=margins)
    assert len(bad) == 1 and bad[0].startswith(f"{key}: 1 of ") and "stored code margin there" in bad[0], bad
    assert float(margins[key].min()) >= fp.MIN_MARGIN  # the stored samples have no near-tie to excuse a change


@pytest.mark.parametrize("tamper", ["flip", "truncate"])
def test_tampered_fingerprint_fails_verify(tamper, tmp_path, capsys):
    zdir = _copy_entry(ENTRY, tmp_path / "zoo")
    assert zoo.main(["--zoo-dir", str(zdir), "verify", ENTRY]) == 0
    f = zdir / zoo.card(ENTRY, zoo_dir=zdir).fingerprint.file
    data = bytearray(f.read_bytes())
    if tamper == "flip":
        data[-100] ^= 0x01  # one bit of a stored output: same size, other hash
    else:
        data = data[:-4]
    f.write_bytes(bytes(data))
    with pytest.raises(zoo.IntegrityError, match="fingerprint file .* (fails its hash check|has .* bytes)"):
        zoo.verify(ENTRY, zoo_dir=zdir)
    with pytest.raises(zoo.IntegrityError, match="fingerprint"):
        zoo.check_fingerprint(ENTRY, zoo_dir=zdir)
    capsys.readouterr()
    assert zoo.main(["--zoo-dir", str(zdir), "verify", ENTRY]) == 1
    assert "FAILED" in capsys.readouterr().out


def test_missing_fingerprint_file_is_named(tmp_path):
    zdir = _copy_entry(ENTRY, tmp_path / "zoo")
    (zdir / zoo.card(ENTRY, zoo_dir=zdir).fingerprint.file).unlink()
    with pytest.raises(zoo.WeightsNotFoundError, match="python -m gala_exp.tasks.publish fingerprint gala.mini"):
        zoo.verify(ENTRY, zoo_dir=zdir)


def test_data_contract_is_read_from_the_resolved_config(tmp_path):
    from gala_exp.synth.mini.corpus import CORPUS_VERSION

    cfg = compose_config(["experiment=zoo_publish", "model=gala"], tmp_path=tmp_path)
    data = OmegaConf.to_container(cfg.data, resolve=True)
    got = data_contract(data, corpus="mini")
    assert got["corpus"] == "mini" and got["corpus_version"] == CORPUS_VERSION
    assert got["corpus_seed"] == cfg.data.mini_seed and got["corpus_scale"] == cfg.data.mini_scale
    for k in ("num_points", "point_scale", "pair_frame", "num_views", "num_keypoints", "native_dim",
              "goal_offset_s", "axis_convention"):
        assert got[k] == cfg.data[k], k
    assert got["image_size"] == list(cfg.data.image_size) and got["sources"] == list(cfg.data.sources)
    assert got["embodiments"] == list(cfg.data.embodiments) and got["frames"] == ["start", "goal"]
    # the shipped card was written from this very config
    assert not contract_differences(zoo.card(ENTRY, zoo_dir=REPO_ZOO).data["contract"], got)
    # a real dataset has no generator version or seed
    assert data_contract({**data, "build_if_missing": False}, corpus="x")["corpus_version"] is None


def test_mismatching_data_config_is_reported(tmp_path, caplog, monkeypatch):
    monkeypatch.delenv("GALA_ZOO", raising=False)
    c = zoo.card(ENTRY, zoo_dir=REPO_ZOO)
    same = compose_config(["experiment=eval", f"zoo={ENTRY}"], tmp_path=tmp_path / "a")
    assert eval_task.data_differences(c, same, data_choice="mini") == []
    other = compose_config(["experiment=eval", f"zoo={ENTRY}", "data.num_points=128", "data.pair_frame=start",
                            "data.mini_seed=3"], tmp_path=tmp_path / "b")
    diffs = eval_task.data_differences(c, other, data_choice="mini")
    assert diffs == ["corpus_seed: card 0, data config 3", "num_points: card 256, data config 128",
                     "pair_frame: card 'own', data config 'start'"], diffs
    assert eval_task.data_differences(c, same, data_choice="gala_mixture")[0].startswith("dataset: card 'mini'")
    # the eval task logs them before loading anything
    monkeypatch.setattr(eval_task, "data_differences", lambda card, cfg: diffs)
    monkeypatch.setattr(eval_task, "load_model", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("stop")))
    with caplog.at_level(logging.WARNING, logger=eval_task.__name__), pytest.raises(RuntimeError, match="stop"):
        eval_task.evaluate(other)
    assert "num_points: card 256, data config 128" in caplog.text and "differs from its card's data" in caplog.text


def test_schema_version_1_cards_still_read_and_version_2_fields_need_version_2():
    raw = zoo.card(ENTRY, zoo_dir=REPO_ZOO).to_dict()
    v1 = {**raw, "card_version": 1, "data": {k: v for k, v in raw["data"].items() if k != "contract"}}
    v1.pop("fingerprint")
    assert zoo.Card.from_dict(v1).fingerprint is None
    with pytest.raises(zoo.CardError, match="fingerprint needs card_version >= 2"):
        zoo.Card.from_dict({**v1, "fingerprint": raw["fingerprint"]})
    bad = {**raw, "data": {**raw["data"], "contract": {"num_points": 256}}}
    with pytest.raises(zoo.CardError, match=r"data.contract lacks \['corpus'"):
        zoo.Card.from_dict(bad)


@pytest.mark.parametrize("name", CARDS)
def test_every_cards_contract_is_the_one_its_config_gives(name, tmp_path):
    """The contract stored on each card equals the one computed from the config the card says built it (its
    publishing overrides and its data overrides, composed now): a config change that would feed a published
    model other data fails here, by key."""
    c = zoo.card(name, zoo_dir=REPO_ZOO)
    overrides = [*c.config.overrides, *c.data.get("overrides", ())]
    cfg = compose_config(overrides, tmp_path=tmp_path)
    assert cfg.data.get("_target_", "").endswith("GalaDataModule"), cfg.data.get("_target_")
    got = data_contract(OmegaConf.to_container(cfg.data, resolve=True), corpus=c.data["dataset"])
    assert not contract_differences(c.data["contract"], got), contract_differences(c.data["contract"], got)
    assert got["num_points"] == cfg.data.num_points and got["sources"] == list(cfg.data.sources)  # not vacuous
    # the control: one changed data value is a named difference
    other = compose_config([*overrides, f"data.num_points={cfg.data.num_points * 2}"], tmp_path=tmp_path / "other")
    changed = data_contract(OmegaConf.to_container(other.data, resolve=True), corpus=c.data["dataset"])
    assert any("num_points" in d for d in contract_differences(c.data["contract"], changed))
