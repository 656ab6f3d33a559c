"""Structured-config schemas (gala_exp.config.schemas): a typo'd key in the stage or the recipe, in a YAML file or on
the command line, is an error naming it; a root key of the wrong type is an error naming it; groups and experiments
still add their own top-level nodes."""

from __future__ import annotations

import shutil

import pytest
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from gala_exp.config.schemas import RootConfig, Stage1Recipe, StageConfig
from gala_testing import CONF, compose_config


def _error_text(exc: BaseException) -> str:
    parts = []
    while exc is not None:
        parts.append(str(exc))
        exc = exc.__cause__
    return "\n".join(parts)


def _copy_conf(tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    return conf


def test_composed_nodes_carry_their_schema(tmp_path):
    cfg = compose_config(["experiment=stage1"], tmp_path=tmp_path)
    assert OmegaConf.get_type(cfg) is RootConfig
    assert OmegaConf.get_type(cfg.stage) is StageConfig and OmegaConf.get_type(cfg.recipe) is Stage1Recipe


@pytest.mark.parametrize(("override", "key"), [("stage.max_step=10", "stage.max_step"),
                                               ("stage.loss_weights.chamfr=2", "stage.loss_weights.chamfr"),
                                               ("recipe.cosine_code=true", "recipe.cosine_code"),
                                               ("sed=43", "sed")])
def test_a_typo_on_the_command_line_names_the_key(override, key, tmp_path):
    with pytest.raises(ConfigCompositionException) as err:
        compose_config([override], tmp_path=tmp_path)
    assert key in _error_text(err.value)


@pytest.mark.parametrize(("override", "key"), [("seed=abc", "seed"), ("torch_threads=many", "torch_threads"),
                                               ("test=maybe", "test"), ("stage.max_steps=lots", "stage.max_steps"),
                                               ("recipe.dead_code_threshold=soon", "recipe.dead_code_threshold")])
def test_a_value_of_the_wrong_type_names_the_key(override, key, tmp_path):
    with pytest.raises(ConfigCompositionException) as err:
        compose_config([override], tmp_path=tmp_path)
    assert f"full_key: {key}" in _error_text(err.value)


@pytest.mark.parametrize(("yaml", "key"), [("stage:\n  max_step: 10\n", "stage.max_step"),
                                           ("stage:\n  loss_weights:\n    chamfr: 2.0\n", "stage.loss_weights.chamfr"),
                                           ("stage:\n  augment:\n    rot: 3.0\n", "stage.augment.rot"),
                                           ("recipe:\n  cosine_code: true\n", "recipe.cosine_code")])
def test_a_typo_in_an_experiment_file_names_the_key(yaml, key, tmp_path):
    conf = _copy_conf(tmp_path)
    (conf / "experiment" / "typo.yaml").write_text("# @package _global_\n" + yaml)
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(["experiment=typo"], tmp_path=tmp_path, conf_dir=conf)
    assert f"full_key: {key}" in _error_text(err.value)


def test_a_typo_in_a_stage_file_names_the_key(tmp_path):
    conf = _copy_conf(tmp_path)
    text = (conf / "stage" / "stage1.yaml").read_text().replace("\nmax_steps:", "\nmax_step:")
    (conf / "stage" / "typo.yaml").write_text(text)
    with pytest.raises(ConfigCompositionException) as err:
        compose_config(["stage=typo"], tmp_path=tmp_path, conf_dir=conf)
    assert "full_key: stage.max_step" in _error_text(err.value)


def test_the_stage_chooses_its_post_fit_callbacks(tmp_path):
    """`callbacks:` in a stage file is a name -> `_target_` node map (the post-fit checks; stage1: the latent
    checks), and a stage may name others."""
    default = OmegaConf.to_container(compose_config([], tmp_path=tmp_path).stage.callbacks)
    assert default == {"collapse_checks": {"_target_": "gala_exp.callbacks.CollapseChecks"}}
    conf = _copy_conf(tmp_path)
    stage = OmegaConf.load(conf / "stage" / "stage1.yaml")
    stage.callbacks = {"check": {"_target_": "builtins.dict", "threshold": 0.5}}
    OmegaConf.save(stage, conf / "stage" / "checked.yaml")
    cfg = compose_config(["stage=checked"], tmp_path=tmp_path, conf_dir=conf)
    assert OmegaConf.to_container(cfg.stage.callbacks) == {"check": {"_target_": "builtins.dict", "threshold": 0.5}}


def test_the_root_stays_open_to_group_and_experiment_nodes(tmp_path):
    cfg = compose_config(["experiment=zoo_publish"], tmp_path=tmp_path)
    assert {"publish", "evaluator", "data", "model", "recipe"} <= set(cfg)
    assert (cfg.seed, cfg.task_name, cfg.zoo, cfg.ckpt_path, cfg.test) == (42, "zoo_publish", None, None, False)
