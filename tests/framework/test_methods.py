"""The method registry (gala_exp.models.methods) is the one list of methods: the probe, the probe protocol, the
tables, the bridge and the YAML sweeps read it, and a made-up method registered here is swept, probed and tabled
without any other list to edit."""

from __future__ import annotations

from pathlib import Path

import pytest
from omegaconf import OmegaConf

from gala_exp.models import methods
from gala_testing import CONF, compose_config

PAPER = ("gala", "gala_wo_pc", "opfa", "metis", "native_kinematics")  # Table IV / App. B, in its order


def test_the_paper_methods_in_table_order_with_their_variants():
    assert methods.names() == PAPER
    assert {m: methods.get(m).geometry for m in PAPER} == {
        "gala": "points_shared", "gala_wo_pc": "none", "opfa": "opfa", "metis": "hand_motion",
        "native_kinematics": "native"}
    assert methods.get("opfa").visual_partner == "gala_wo_pc" and not methods.get("opfa").has_visual
    assert methods.by_geometry("hand_motion").name == "metis"
    with pytest.raises(KeyError, match="unknown method"):
        methods.get("nope")
    with pytest.raises(ValueError, match="already registered"):
        methods.register(methods.Method("gala", "GALA", geometry="points_shared", streams="shared"))


@pytest.mark.parametrize("name", PAPER)
def test_each_method_has_its_conf_deltas(name, tmp_path):
    m = methods.get(name)
    cfg = compose_config([f"model={name}"], tmp_path=tmp_path, return_hydra_config=True)
    assert cfg.hydra.runtime.choices["model/geometry"] == m.geometry  # the variant conf/model/<name>.yaml picks
    assert (CONF / "model" / "tokenizer" / f"{name}.yaml").is_file()
    assert (Path(__file__).resolve().parents[2] / "zoo" / f"{m.zoo_entry}.yaml").is_file()


def test_probe_checkpoint_slots_are_the_registry():
    """conf/probe/app_b.yaml keeps one literal slot per method (the keys `probe.checkpoints.<method>=` overrides
    need); they must be the registry's names."""
    raw = OmegaConf.load(CONF / "probe" / "app_b.yaml")
    assert tuple(raw.checkpoints) == methods.names()


def _sweep(cfg, key: str) -> list[str]:
    """The values Hydra's basic sweeper runs for ``key`` (its params, resolved, parsed as it parses them)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    value = dict(cfg.hydra.sweeper.params)[key]  # DictConfig access resolves ${gala:methods}
    (override,) = OverridesParser.create().parse_overrides([f"{key}={value}"])
    return list(override.sweep_string_iterator())


def test_sweeps_read_the_registry(tmp_path):
    probe = compose_config(["experiment=probe_table"], tmp_path=tmp_path, return_hydra_config=True)
    assert _sweep(probe, "probe.method") == list(PAPER)
    app_c = compose_config(["experiment=app_c"], tmp_path=tmp_path, return_hydra_config=True)
    assert _sweep(app_c, "model/tokenizer") == list(PAPER)
    app_c_sim = compose_config(["experiment=app_c_sim"], tmp_path=tmp_path / "sim", return_hydra_config=True)
    assert _sweep(app_c_sim, "model/tokenizer") == [f"{m}_sim" for m in PAPER] + ["none"]
    with pytest.raises(ValueError, match="zoo tag"):
        methods.sweep_value("sim,none")
    zoo = compose_config(["experiment=probe_table_zoo"], tmp_path=tmp_path)
    assert OmegaConf.to_container(zoo.probe.checkpoints, resolve=True) == {m: f"zoo:{m}.mini" for m in PAPER}


def test_a_made_up_method_is_swept_probed_and_tabled(tmp_path):
    from gala_exp.eval import probe, tables
    from gala_exp.models.probe.module import streams_for

    twin = methods.Method("gala_twin", "GALA twin", geometry="points_shared", streams="shared")
    methods.register(twin)
    try:
        cfg = compose_config(["experiment=probe_table", "+probe.checkpoints.gala_twin=zoo:gala.mini"],
                             tmp_path=tmp_path, return_hydra_config=True)
        assert _sweep(cfg, "probe.method") == [*PAPER, "gala_twin"]
        job = compose_config(["experiment=probe", "probe.method=gala_twin", "+probe.checkpoints.gala_twin=zoo:gala.mini"],
                             tmp_path=tmp_path)
        assert probe.stage1_sources(job) == ("zoo:gala.mini", None)
        assert streams_for("gala_twin") == streams_for("gala")
        keys = [(f"probe.method={m}",) for m in ("gala_twin", "gala")]
        labels = tables._labels(keys)
        assert sorted(labels[k] for k in keys) == ["GALA", "GALA twin"]
        assert [k[0] for k in sorted(keys, key=lambda k: tables._order(k, labels[k]))] == [
            "probe.method=gala", "probe.method=gala_twin"]  # registration order is table order
    finally:
        methods.unregister("gala_twin")
    assert "gala_twin" not in methods.names()


@pytest.mark.parametrize("method", PAPER)
def test_every_method_has_a_simulator_tokenizer_and_its_publish_command(method, tmp_path):
    """`model/tokenizer=<method>_sim` reads zoo entry <method>.sim, which `experiment=zoo_publish_sim model=<method>`
    writes: the publish job names the entry by its model choice, not by a fixed architecture."""
    cfg = compose_config(["model=vla", f"model/tokenizer={method}_sim"], tmp_path=tmp_path)
    assert cfg.model.stage1.name == f"{method}.sim"
    base = OmegaConf.load(CONF / "model" / "tokenizer" / f"{method}.yaml").visual_stage1  # the .mini pairing
    assert (cfg.model.visual_stage1 is None) == (base is None)
    if base is not None:
        assert cfg.model.visual_stage1.name == base.name.replace(".mini", ".sim")
    pub = compose_config(["experiment=zoo_publish_sim", f"model={method}"], tmp_path=tmp_path / "pub",
                         return_hydra_config=True)
    assert pub.publish.arch is None and pub.publish.tag == "sim"
    assert pub.hydra.runtime.choices.model == method and "{arch}" in pub.publish.description
