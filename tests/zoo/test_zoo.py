"""gala_exp.zoo: publish -> load round trip, and every bad input fails clearly with nothing half-loaded.

Fast (no corpus): the model is a tiny normalised linear layer defined here (its normaliser statistics are buffers,
as in the real models), built from a config node written in this file. References are independent of the zoo
code: hashlib for the hash, safetensors' own reader for the file, the in-memory model for the weights.
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import pytorch_lightning as pl
import torch
import yaml
from safetensors import safe_open
from torch import nn

from gala_testing import REPO, compose_config
from gala_exp import tasks, zoo
from gala_exp.eval import evaluate as evaluate_mod
from gala_exp.eval.recon import ReconEvaluator
from gala_exp.tasks import eval as eval_task
from gala_exp.tasks import fit as fit_task
from gala_exp.tasks.publish import publish as publish_task

NAME = "tiny.test"
TARGET = f"{__name__}.NormalisedLinear"


class NormalisedLinear(nn.Module):
    """``x (B, in_dim) -> Linear((x - mean) / std) (B, out_dim)``; ``mean``/``std`` are buffers (the normaliser)."""

    built = 0  # constructions, to show that a failed check happens before anything is built

    def __init__(self, in_dim: int, out_dim: int) -> None:
        super().__init__()
        type(self).built += 1
        self.register_buffer("mean", torch.zeros(in_dim))
        self.register_buffer("std", torch.ones(in_dim))
        self.linear = nn.Linear(in_dim, out_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.linear((x - self.mean) / self.std)


def tiny_model(seed: int = 0, in_dim: int = 4, out_dim: int = 3) -> NormalisedLinear:
    torch.manual_seed(seed)
    m = NormalisedLinear(in_dim, out_dim)
    data = torch.randn(64, in_dim) * 3.0 + 1.5
    m.mean.copy_(data.mean(0))
    m.std.copy_(data.std(0))
    return m


@torch.no_grad()
def output_mean(model: nn.Module) -> float:
    return float(model.eval()(torch.ones(2, 4)).mean())


def resolved(in_dim: int = 4, out_dim: int = 3) -> dict:
    return {"_target_": TARGET, "in_dim": in_dim, "out_dim": out_dim}


METRICS = [{"name": "mse", "value": 0.25, "evaluator": "recon", "protocol": "toy protocol", "seeds": [42],
            "split": "val"}]


def publish_tiny(zoo_dir: Path, model: nn.Module | None = None, **kw) -> zoo.Card:
    args = dict(name=NAME, description="a tiny test entry", overrides=["experiment=zoo_publish", "model=tiny"],
                resolved_config=resolved(), data={"dataset": "synthetic", "seed": 0, "steps": 5}, metrics=METRICS,
                zoo_dir=zoo_dir, code_version="0123abc")
    args.update(kw)
    return zoo.publish(model if model is not None else tiny_model(), **args)


@pytest.fixture
def zdir(tmp_path) -> Path:
    return tmp_path / "zoo"


@pytest.fixture
def published(zdir):
    model = tiny_model()
    card = publish_tiny(zdir, model)
    return model, card


def edit_card(zdir: Path, edit) -> None:
    path = zdir / f"{NAME}.yaml"
    raw = yaml.safe_load(path.read_text())
    edit(raw)
    path.write_text(yaml.safe_dump(raw, sort_keys=False))


# ------------------------------------------------------------------------------------------------ round trip
def test_publish_then_load_round_trip(published, zdir):
    model, card = published
    weights = zdir / f"{NAME}.safetensors"
    assert sorted(p.name for p in zdir.iterdir()) == [f"{NAME}.safetensors", f"{NAME}.yaml"]  # no temp files left
    assert card.weights.size == weights.stat().st_size
    assert card.weights.sha256 == hashlib.sha256(weights.read_bytes()).hexdigest()
    with safe_open(str(weights), framework="pt") as f:  # safetensors' own reader: the file holds the state dict
        assert set(f.keys()) == set(model.state_dict())
        assert f.metadata()["zoo_name"] == NAME
        assert torch.equal(f.get_tensor("mean"), model.mean)

    assert zoo.list(zoo_dir=zdir) == [NAME]
    loaded = zoo.load(NAME, zoo_dir=zdir)
    assert isinstance(loaded, NormalisedLinear) and not loaded.training
    original = model.state_dict()
    assert set(loaded.state_dict()) == set(original)
    for k, v in loaded.state_dict().items():
        assert torch.equal(v, original[k]), k
    assert not torch.equal(loaded.mean, torch.zeros(4)) and not torch.equal(loaded.std, torch.ones(4))
    x = torch.randn(5, 4)
    assert torch.equal(loaded(x), model.eval()(x))
    assert zoo.verify(NAME, zoo_dir=zdir) == weights


def test_card_fields_round_trip(published, zdir):
    _, card = published
    raw = yaml.safe_load((zdir / f"{NAME}.yaml").read_text())
    assert raw["name"] == NAME and raw["arch"] == "tiny" and raw["tag"] == "test"
    assert raw["config"] == {"overrides": ["experiment=zoo_publish", "model=tiny"], "resolved": resolved()}
    assert raw["weights"]["file"] == f"{NAME}.safetensors" and raw["weights"]["format"] == "safetensors"
    assert raw["data"] == {"dataset": "synthetic", "seed": 0, "steps": 5}
    assert raw["metrics"] == METRICS and raw["license"] == "Apache-2.0" and raw["code_version"] == "0123abc"
    again = zoo.card(NAME, zoo_dir=zdir)
    assert again == card
    assert again.metric("mse").value == 0.25
    with pytest.raises(KeyError, match="mse"):
        again.metric("chamfer_pred")
    with pytest.raises(AttributeError):
        again.name = "other"  # frozen
    with pytest.raises(TypeError):
        again.config.resolved["in_dim"] = 9  # read-only view


def test_default_zoo_dir_follows_env(published, zdir, monkeypatch):
    monkeypatch.setenv("GALA_ZOO", str(zdir))
    assert zoo.zoo_root() == zdir and zoo.list() == [NAME]
    monkeypatch.delenv("GALA_ZOO")
    assert zoo.zoo_root() == REPO / "zoo"


def test_republishing_replaces_the_entry(published, zdir):
    new = tiny_model(seed=1)
    card = publish_tiny(zdir, new)
    assert card.weights.sha256 != published[1].weights.sha256
    assert torch.equal(zoo.load(NAME, zoo_dir=zdir).linear.weight, new.linear.weight)


# ------------------------------------------------------------------------------------------------ bad input
def test_unknown_name_suggests_the_closest(published, zdir):
    with pytest.raises(KeyError) as err:
        zoo.load("tiny.tset", zoo_dir=zdir)
    assert "'tiny.test'" in str(err.value) and "did you mean" in str(err.value)
    with pytest.raises(KeyError, match="no zoo entry 'nothing_like_it'"):
        zoo.card("nothing_like_it", zoo_dir=zdir)
    assert (zdir / "../zoo/tiny.test.yaml").is_file()
    with pytest.raises(KeyError):  # a name is a stem in the zoo, not a path, even one that leads back into it
        zoo.card("../zoo/tiny.test", zoo_dir=zdir)


def test_hash_mismatch_names_file_and_both_hashes(published, zdir):
    weights = zdir / f"{NAME}.safetensors"
    data = bytearray(weights.read_bytes())
    data[-3] ^= 0x01  # one bit of a tensor value: same size, still a parseable file
    weights.write_bytes(bytes(data))
    actual = hashlib.sha256(bytes(data)).hexdigest()
    before = NormalisedLinear.built
    with pytest.raises(zoo.IntegrityError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    msg = str(err.value)
    assert str(weights) in msg and published[1].weights.sha256 in msg and actual in msg
    assert NormalisedLinear.built == before  # failed before any model was built
    with pytest.raises(zoo.IntegrityError, match=actual):
        zoo.verify(NAME, zoo_dir=zdir)
    # Without verification the flipped bit loads: the hash check is what caught it.
    unverified = zoo.load(NAME, zoo_dir=zdir, verify=False).state_dict()
    assert any(not torch.equal(v, published[0].state_dict()[k]) for k, v in unverified.items())


@pytest.mark.parametrize("change", ["append", "truncate"])
def test_size_mismatch(published, zdir, change):
    weights = zdir / f"{NAME}.safetensors"
    data = weights.read_bytes()
    weights.write_bytes(data + b"\0" if change == "append" else data[:-1])
    before = NormalisedLinear.built
    with pytest.raises(zoo.IntegrityError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    assert str(weights) in str(err.value)
    assert f"has {len(data) + (1 if change == 'append' else -1)} bytes" in str(err.value)
    assert f"says {len(data)}" in str(err.value)
    assert NormalisedLinear.built == before


def test_weights_that_do_not_fit_the_config(published, zdir):
    edit_card(zdir, lambda raw: raw["config"]["resolved"].update(out_dim=5))
    with pytest.raises(zoo.StateDictMismatchError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    msg = str(err.value)
    assert "linear.weight: weights (3, 4) vs model (5, 4)" in msg and "linear.bias: weights (3,) vs model (5,)" in msg
    assert "missing" not in msg and "unexpected" not in msg

    edit_card(zdir, lambda raw: raw["config"].update(
        resolved={"_target_": "torch.nn.Linear", "in_features": 4, "out_features": 3}))
    with pytest.raises(zoo.StateDictMismatchError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    msg = str(err.value)
    assert "2 missing key(s) [bias, weight]" in msg
    assert "4 unexpected key(s) [linear.bias, linear.weight, mean, std]" in msg


def test_a_mismatch_leaves_the_model_untouched():
    state = tiny_model(seed=3, out_dim=5).state_dict()  # mean/std fit, the linear layer does not
    target = NormalisedLinear(4, 3)
    before = {k: v.clone() for k, v in target.state_dict().items()}
    with pytest.raises(zoo.StateDictMismatchError, match="shape mismatch"):
        zoo.load_state_dict_strict(target, state, source="test weights")
    for k, v in target.state_dict().items():
        assert torch.equal(v, before[k]), k
    # torch's strict load alone would have copied the fitting buffers before raising:
    with pytest.raises(RuntimeError):
        target.load_state_dict(state, strict=True)
    assert torch.equal(target.mean, state["mean"])


def test_card_with_missing_fields_names_them(published, zdir):
    def drop(raw):
        del raw["license"]
        del raw["weights"]["sha256"]
        del raw["metrics"][0]["split"]

    edit_card(zdir, drop)
    with pytest.raises(zoo.CardError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    msg = str(err.value)
    assert "missing field(s)" in msg
    for field in ("license", "weights.sha256", "metrics[0].split"):
        assert field in msg
    assert "tiny.test.yaml" in msg


@pytest.mark.parametrize("edit, message", [
    (lambda raw: raw.update(name="tiny.other"), "must equal the file name's stem 'tiny.test'"),
    (lambda raw: raw["weights"].update(sha256="abc"), "64 lowercase hex"),
    (lambda raw: raw["weights"].update(file="../elsewhere.safetensors"), "relative to the zoo directory"),
    (lambda raw: raw["weights"].update(format="pickle"), "weights.format must be 'safetensors'"),
    (lambda raw: raw["config"]["resolved"].update(in_dim="${data.in_dim}"), "interpolations left"),
    (lambda raw: raw["metrics"][0].update(value=float("nan")), "finite number"),
    (lambda raw: raw.update(licence="MIT"), "unknown field(s) ['licence']"),
    (lambda raw: raw.update(card_version=99), "card_version 99"),
])
def test_malformed_cards(published, zdir, edit, message):
    edit_card(zdir, edit)
    with pytest.raises(zoo.CardError) as err:
        zoo.card(NAME, zoo_dir=zdir)
    assert message in str(err.value)


@pytest.mark.parametrize("remote", [{"url": "https://example.org/tiny.test.safetensors"},
                                    {"hub_id": "someone/tiny-test"}])
def test_remote_only_weights_are_never_downloaded(published, zdir, remote, monkeypatch):
    (zdir / f"{NAME}.safetensors").unlink()
    edit_card(zdir, lambda raw: raw["weights"].update(remote))

    def no_network(*args, **kwargs):
        raise AssertionError("gala_exp.zoo tried to open a network connection")

    monkeypatch.setattr(socket.socket, "connect", no_network)
    monkeypatch.setattr(socket, "create_connection", no_network)
    with pytest.raises(zoo.WeightsNotFoundError) as err:
        zoo.load(NAME, zoo_dir=zdir)
    msg = str(err.value)
    assert "no network access" in msg and str(zdir / f"{NAME}.safetensors") in msg
    assert next(iter(remote.values())) in msg and published[1].weights.sha256 in msg


def test_missing_local_weights_say_how_to_rebuild(published, zdir):
    (zdir / f"{NAME}.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match="python run.py experiment=zoo_publish model=tiny"):
        zoo.weights_path(NAME, zoo_dir=zdir)


def test_publish_refuses_what_could_not_be_loaded(zdir):
    with pytest.raises(zoo.StateDictMismatchError, match="linear.weight: weights \\(3, 4\\) vs model \\(6, 4\\)"):
        publish_tiny(zdir, resolved_config=resolved(out_dim=6))
    with pytest.raises(zoo.CardError, match="interpolations"):
        publish_tiny(zdir, resolved_config={**resolved(), "in_dim": "${data.in_dim}"})
    with pytest.raises(zoo.CardError, match="<arch>.<tag>"):
        publish_tiny(zdir, name="tiny")
    with pytest.raises(zoo.CardError, match="finite number"):
        publish_tiny(zdir, metrics=[{**METRICS[0], "value": float("inf")}])
    with pytest.raises(zoo.CardError, match="missing field"):
        publish_tiny(zdir, data={"dataset": "synthetic"})
    assert not zdir.exists() or not any(zdir.iterdir())  # nothing written, not even temporary files


def test_tied_weights_are_published(zdir):
    model = nn.Sequential(nn.Linear(3, 3, bias=False), nn.Linear(3, 3, bias=False))
    model[1].weight = model[0].weight  # one tensor under two names: safetensors refuses aliases as they are
    node = {"_target_": "torch.nn.Sequential",
            "_args_": [{"_target_": "torch.nn.Linear", "in_features": 3, "out_features": 3, "bias": False}] * 2}
    zoo.publish(model, name="tied.test", description="tied", overrides=[], resolved_config=node,
                data={"dataset": "none", "seed": 0, "steps": 0}, metrics=[], zoo_dir=zdir, code_version="x")
    loaded = zoo.load("tied.test", zoo_dir=zdir)
    assert torch.equal(loaded[0].weight, model[0].weight) and torch.equal(loaded[1].weight, model[0].weight)


# ------------------------------------------------------------------------------------------------ CLI
def test_cli_list_verify_show(published, zdir, capsys):
    assert zoo.main(["--zoo-dir", str(zdir), "list"]) == 0
    out = capsys.readouterr().out
    for text in (NAME, "tiny", "synthetic (5 steps, seed 0)", "mse=0.25", "Apache-2.0", "name", "key metrics"):
        assert text in out
    assert zoo.main(["--zoo-dir", str(zdir), "verify"]) == 0
    assert "1 of 1 verified" in capsys.readouterr().out
    assert zoo.main(["--zoo-dir", str(zdir), "show", NAME]) == 0
    shown = capsys.readouterr().out
    assert "description: a tiny test entry" in shown and "(verified)" in shown

    weights = zdir / f"{NAME}.safetensors"
    weights.write_bytes(weights.read_bytes()[:-1])
    assert zoo.main(["--zoo-dir", str(zdir), "verify"]) == 1
    assert "FAILED" in capsys.readouterr().out
    assert zoo.main(["--zoo-dir", str(zdir), "show", "tiny.tset"]) == 2
    assert "did you mean 'tiny.test'" in capsys.readouterr().err


def test_the_zoo_is_a_leaf_store():
    """gala_exp/zoo imports no task, no evaluator and no training code (at module level or inside a function): the
    old zoo.py -> eval/evaluate.py -> eval/probe_task.py -> zoo.py cycle, and zoo.py's import of train.fit, are gone.
    What it builds models with is gala_exp.models.factory."""
    import ast

    below = ("gala_exp.zoo", "gala_exp.models.factory", "gala_exp.provenance", "gala_exp.moved")
    for path in sorted((REPO / "src" / "gala_exp" / "zoo").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            for name in names:
                assert not name.startswith("gala_exp") or name.startswith(below), f"{path.name} imports {name}"


def test_python_dash_m_list_on_an_empty_zoo(tmp_path):
    env = {**os.environ, "GALA_ZOO": str(tmp_path / "empty")}
    proc = subprocess.run([sys.executable, "-m", "gala_exp.zoo", "list"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "no cards in" in proc.stdout


# ------------------------------------------------------------------------------------------------ eval task
class OutputMeanEvaluator:
    """Stand-in evaluator: the mean output of the loaded model on a fixed input."""

    name = "output_mean"
    split = "val"
    protocol = "mean of model(torch.ones(2, 4))"

    def __call__(self, model, cfg, source):
        return {"output_mean": output_mean(model), "source_is_zoo": float(source.zoo is not None)}


def test_eval_task_from_the_zoo(published, zdir, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("GALA_ZOO", str(zdir))
    cfg = compose_config(["experiment=eval", f"zoo={NAME}"], tmp_path=tmp_path)
    assert cfg.task._target_ == "gala_exp.tasks.eval.evaluate"
    cfg.evaluator = {"_target_": f"{__name__}.OutputMeanEvaluator"}
    metrics = tasks.main(cfg)
    expected = output_mean(published[0])
    assert metrics["output_mean"] == pytest.approx(expected, abs=1e-7) and metrics["source_is_zoo"] == 1.0
    record = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert record["status"] == "ok" and record["checkpoint"] == f"zoo:{NAME}"
    assert record["metrics"]["output_mean"] == pytest.approx(expected, abs=1e-7)
    out = capsys.readouterr().out
    assert "output_mean" in out and f"on zoo:{NAME}" in out


def test_eval_task_needs_exactly_one_model(tmp_path):
    cfg = compose_config(["experiment=eval"], tmp_path=tmp_path)
    with pytest.raises(ValueError, match="nothing to evaluate.*zoo=gala.mini.*ckpt_path="):
        eval_task.evaluate(cfg)
    cfg = compose_config(["experiment=eval", "zoo=gala.mini", "ckpt_path=/x.ckpt"], tmp_path=tmp_path)
    with pytest.raises(ValueError, match="both zoo"):
        eval_task.evaluate(cfg)


def test_eval_task_unknown_entry(published, zdir, tmp_path, monkeypatch):
    monkeypatch.setenv("GALA_ZOO", str(zdir))
    cfg = compose_config(["experiment=eval", "zoo=tiny.tst"], tmp_path=tmp_path)
    with pytest.raises(KeyError, match="did you mean 'tiny.test'"):
        eval_task.evaluate(cfg)


def test_eval_and_publish_experiments_compose(tmp_path):
    cfg = compose_config(["experiment=eval", "zoo=gala.mini", "evaluator=motion_probe"], tmp_path=tmp_path)
    assert cfg.evaluator._target_ == "gala_exp.eval.evaluate.MotionProbeEvaluator"
    assert cfg.probe.method == "gala" and cfg.task_name == "eval"
    # the probe reads the data's state width, as experiment=probe does (the mini corpus pads state to 44-d;
    # App. B's 21 would refuse every mini-corpus entry)
    probe_cfg = compose_config(["experiment=probe"], tmp_path=tmp_path)
    assert cfg.probe.model.state_dim is None and probe_cfg.probe.model.state_dim is None
    cfg = compose_config(["experiment=eval", "zoo=gala.mini"], tmp_path=tmp_path)
    assert cfg.evaluator._target_ == "gala_exp.eval.recon.ReconEvaluator" and cfg.evaluator.split == "val"
    cfg = compose_config(["experiment=zoo_publish", "model=metis", "seed=43"], tmp_path=tmp_path)
    assert cfg.task._target_ == "gala_exp.tasks.publish.publish" and cfg.publish.tag == "mini"
    assert cfg.evaluator._target_ == "gala_exp.eval.recon.ReconEvaluator" and cfg.evaluator.seed == 43


def test_motion_probe_evaluator_delegates_with_the_zoo_source(published, zdir, tmp_path, monkeypatch):
    from gala_exp.eval import probe as probe_protocol

    seen = {}

    def fake_probe(cfg):
        seen.update(zoo=cfg.zoo, method=cfg.probe.method, ckpt=cfg.probe.stage1_ckpt, partner=cfg.probe.visual_ckpt)
        return {"pos_err_m": 0.01}, "best.ckpt"

    monkeypatch.setattr(probe_protocol, "run_probe", fake_probe)
    monkeypatch.setenv("GALA_ZOO", str(zdir))
    publish_tiny(zdir, name="opfa.test")
    cfg = compose_config(["experiment=eval", "zoo=opfa.test", "evaluator=motion_probe"], tmp_path=tmp_path)
    ev = evaluate_mod.MotionProbeEvaluator()
    out = ev(model=None, cfg=cfg, source=evaluate_mod.ModelSource(zoo="opfa.test"))
    assert out == {"pos_err_m": 0.01}
    assert seen == {"zoo": "opfa.test", "method": "opfa", "ckpt": None, "partner": "zoo:gala_wo_pc.test"}
    assert cfg.probe.method == "gala"  # the run's config is not modified
    with pytest.raises(ValueError, match="method 'tiny'"):
        ev(model=None, cfg=cfg, source=evaluate_mod.ModelSource(zoo=NAME))


# ------------------------------------------------------------------------------------------------ publish task
def test_publish_task_trains_evaluates_and_publishes(zdir, tmp_path, monkeypatch):
    """The task's wiring, with `fit` replaced by a stand-in that writes a Lightning-style checkpoint."""
    trained = tiny_model(seed=7)
    ckpt = tmp_path / "last.ckpt"
    torch.save({"state_dict": trained.state_dict(), "global_step": 11}, ckpt)
    monkeypatch.setattr(fit_task, "fit", lambda cfg: ({"global_step": 11, "train/loss": 0.1}, str(ckpt)))
    cfg = compose_config(["experiment=zoo_publish", "publish.arch=tiny", "publish.tag=test",
                          "publish.dataset=synthetic", f"publish.zoo_dir={zdir}", "seed=44"], tmp_path=tmp_path)
    cfg.model = resolved()
    cfg.evaluator = {"_target_": f"{__name__}.OutputMeanEvaluator"}
    metrics, path = publish_task(cfg)
    expected = output_mean(trained)
    assert metrics["output_mean"] == pytest.approx(expected, abs=1e-7) and metrics["global_step"] == 11
    assert path == str(ckpt)
    card = zoo.card(NAME, zoo_dir=zdir)
    assert card.config.overrides == ("experiment=zoo_publish", "model=tiny")  # no Hydra job: the fallback
    data = dict(card.data)
    contract = data.pop("contract")
    assert data == {"dataset": "synthetic", "seed": 44, "steps": 11, "overrides": ()}
    assert contract["corpus"] == "synthetic" and contract["num_points"] == cfg.data.num_points  # from cfg.data
    assert card.fingerprint is None  # a toy model: only stage-1 models are fingerprinted
    m = card.metric("output_mean")
    assert (m.evaluator, m.protocol, m.seeds, m.split) == ("output_mean", OutputMeanEvaluator.protocol, (44,), "val")
    assert m.value == pytest.approx(expected, abs=1e-7)
    assert "tiny" in card.description and card.license == "Apache-2.0"
    loaded = zoo.load(NAME, zoo_dir=zdir)
    assert all(torch.equal(v, trained.state_dict()[k]) for k, v in loaded.state_dict().items())


# ------------------------------------------------------------------------------------------------ recon evaluator
class LoggingModule(pl.LightningModule):
    """Logs what the stage-1 module logs, from known numbers: val/chamfer_pred = mean of the batch values."""

    def __init__(self):
        super().__init__()
        self.w = nn.Parameter(torch.zeros(()))

    def validation_step(self, batch, batch_idx):
        (x,) = batch
        self.log("val/chamfer_pred", x.mean(), batch_size=x.shape[0])
        self.log("val/codebook/geometric/perplexity", x.max(), batch_size=x.shape[0])


class ValuesData(pl.LightningDataModule):
    def __init__(self, values: torch.Tensor, batch_size: int):
        super().__init__()
        self.values, self.batch_size = values, batch_size

    def val_dataloader(self):
        return torch.utils.data.DataLoader(torch.utils.data.TensorDataset(self.values), batch_size=self.batch_size)


def test_recon_evaluator_runs_the_modules_validation(tmp_path):
    x = torch.arange(24, dtype=torch.float32)
    dm = ValuesData(x, batch_size=6)
    quiet = {"enable_progress_bar": False, "default_root_dir": str(tmp_path)}
    out = ReconEvaluator(trainer=quiet).evaluate(LoggingModule(), dm)
    # epoch means over 4 equal batches: the mean of everything, and the mean of the batch maxima (5, 11, 17, 23)
    assert out == {"chamfer_pred": pytest.approx(11.5), "codebook/geometric/perplexity": pytest.approx(14.0)}
    two = ReconEvaluator(limit_batches=2, trainer=quiet).evaluate(LoggingModule(), dm)
    assert two["chamfer_pred"] == pytest.approx(5.5)
    assert "first 2 batches" in ReconEvaluator(limit_batches=2).protocol
    with pytest.raises(KeyError, match="visual_pred.*logged"):
        ReconEvaluator(metrics=["visual_pred"], trainer=quiet).evaluate(LoggingModule(), dm)
    with pytest.raises(ValueError, match="split must be"):
        ReconEvaluator(split="train")


def test_recon_evaluator_ignores_the_runs_batch_limits(tmp_path):
    """A debug or trainer limit of the run must not change what a card's protocol says was measured."""
    cfg = compose_config(["experiment=eval", "trainer.limit_val_batches=1", "trainer.fast_dev_run=true",
                          "trainer.enable_progress_bar=false", "callbacks=none"], tmp_path=tmp_path)
    ev = ReconEvaluator()
    out = ev.evaluate(LoggingModule(), ValuesData(torch.arange(24, dtype=torch.float32), 6), ev.make_trainer(cfg))
    assert out["chamfer_pred"] == pytest.approx(11.5)  # all four batches


# ------------------------------------------------------------------------------------------------ the real model
@pytest.mark.parametrize("arch", ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"])
def test_stage1_module_round_trip(arch, zdir, tmp_path):
    """The real LatentActionModule (narrow latent), from its composed config: buffers (codebooks, their usage
    counters) travel with the parameters, and the variant comes back."""
    import hydra

    from gala_exp.models import methods

    cfg = compose_config([f"model={arch}", "model.latent_dim=32"], tmp_path=tmp_path)
    model = hydra.utils.instantiate(cfg.model)
    with torch.no_grad():  # buffers away from their initial values, so the comparison can fail
        cb = model.geometric_codebook if model.geometric_codebook is not None else model.visual_codebook
        cb.codebook.normal_()
        cb.steps_since_used.fill_(7)
    card = zoo.publish(model, name=f"{arch}.test", description="tiny", overrides=[f"model={arch}"],
                       resolved_config=cfg.model, data={"dataset": "mini", "seed": 42, "steps": 0}, metrics=[],
                       zoo_dir=zdir, code_version="x")
    assert card.config.resolved["latent_dim"] == 32 and "${" not in (zdir / f"{arch}.test.yaml").read_text()
    loaded = zoo.load(f"{arch}.test", zoo_dir=zdir)
    assert type(loaded) is type(model) and loaded.geometry.name == methods.get(arch).geometry
    original = model.state_dict()
    assert set(loaded.state_dict()) == set(original)
    for k, v in loaded.state_dict().items():
        assert torch.equal(v, original[k]), k
