"""The recipe group (conf/recipe/): the stage-1 switches every model part reads as `${recipe.<key>}`, one file per
recipe. recipe=stage1_paper (the default) holds no CPU-only switch; recipe=stage1_cpu (experiment=stage1 and the zoo's
*.mini entries) documents every switch it turns on as not in the paper."""

from __future__ import annotations

import re
import shutil
from dataclasses import fields

import pytest
from omegaconf import OmegaConf

from gala_exp.config.schemas import Stage1Recipe
from gala_testing import CONF, compose_config
from test_stage1_paper import MODELS, PAPER_RECIPE

RECIPES = sorted(p.stem for p in (CONF / "recipe").glob("stage1_*.yaml"))
# Where each switch lands in a composed model (None: that model has no such node), checked under both recipes.
READERS = {
    "motion_tokens": "model.transformer.motion_tokens",
    "point_decoder_start_tokens": "model.geometry.decoder_start_tokens",
    "point_decoder_latent_norm": "model.geometry.decoder_latent_norm",
    "cosine_codes": ("model.visual_codebook.cosine", "model.geometric_codebook.cosine"),
    "dead_code_threshold": ("model.visual_codebook.dead_code_threshold",
                            "model.geometric_codebook.dead_code_threshold"),
    "visual_entropy_weight": "model.visual_codebook.entropy_weight",
    "geometric_entropy_weight": "model.geometric_codebook.entropy_weight",
    "visual_decoder_film": "model.visual_decoder.film",
    "visual_encoder_frozen": "model.visual_encoder.frozen",
    "visual_encoder_channels": "model.visual_encoder.channels",
}


def _recipe_file_values(name: str) -> dict:
    cfg = OmegaConf.load(CONF / "recipe" / f"{name}.yaml")
    return {k: OmegaConf.to_container(cfg)[k] for k in cfg if k != "defaults"}


def _line_of(name: str, key: str) -> str:
    text = (CONF / "recipe" / f"{name}.yaml").read_text()
    (line,) = [ln for ln in text.splitlines() if re.match(rf"{key}:", ln)]
    return line


def test_recipes_state_every_switch_of_the_schema():
    keys = {f.name for f in fields(Stage1Recipe)}
    assert set(READERS) == keys == set(PAPER_RECIPE)
    for name in RECIPES:
        assert set(_recipe_file_values(name)) == keys, name
        assert all("#" in _line_of(name, k) for k in keys), f"recipe/{name}.yaml: a key without a comment"


def test_paper_recipe_holds_no_cpu_only_switch():
    assert _recipe_file_values("stage1_paper") == PAPER_RECIPE
    assert "not in the paper" not in (CONF / "recipe" / "stage1_paper.yaml").read_text()


def test_every_switch_the_cpu_recipe_changes_is_documented_as_not_in_the_paper():
    cpu = _recipe_file_values("stage1_cpu")
    changed = {k for k in cpu if cpu[k] != PAPER_RECIPE[k]}
    assert changed  # the CPU recipe exists because of these switches
    for key in cpu:
        marked = "not in the paper" in _line_of("stage1_cpu", key).split("#", 1)[1]
        assert marked == (key in changed), f"recipe/stage1_cpu.yaml {key}: changed={key in changed}, marked={marked}"


@pytest.mark.parametrize(("experiment", "recipe"), [(None, "stage1_paper"), ("stage1_paper", "stage1_paper"),
                                                    ("stage1", "stage1_cpu"), ("zoo_publish", "stage1_cpu")])
def test_experiments_choose_their_recipe(experiment, recipe, tmp_path):
    cfg = compose_config([f"experiment={experiment}"] if experiment else [], tmp_path=tmp_path)
    assert OmegaConf.to_container(cfg.recipe) == _recipe_file_values(recipe)
    assert OmegaConf.get_type(cfg.recipe) is Stage1Recipe
    assert "anti_collapse" not in cfg


def _select_all(cfg, where):
    return [OmegaConf.select(cfg, w) for w in ((where,) if isinstance(where, str) else where)]


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("recipe", RECIPES)
def test_every_switch_reaches_its_readers(model, recipe, tmp_path):
    cfg = compose_config([f"model={model}", f"recipe={recipe}"], tmp_path=tmp_path)
    OmegaConf.resolve(cfg)
    values, read = _recipe_file_values(recipe), set()
    for key, where in READERS.items():
        for node in ((where,) if isinstance(where, str) else where):
            parent, leaf = node.rsplit(".", 1)
            if OmegaConf.select(cfg, parent) is None or leaf not in OmegaConf.select(cfg, parent):
                continue  # the model has no such part (OPFA's visual nodes, w/o PC's geometric codebook, ...)
            got = OmegaConf.select(cfg, node)
            got = OmegaConf.to_container(got) if OmegaConf.is_config(got) else got
            assert got == values[key], f"model={model} recipe={recipe}: {node} = {got!r}, recipe.{key} = {values[key]}"
            read.add(key)
    if model == "gala":  # GALA has every part, so it reads every switch
        assert read == set(READERS)


def test_a_single_switch_overrides_on_the_command_line(tmp_path):
    cfg = compose_config(["experiment=stage1", "recipe.cosine_codes=false"], tmp_path=tmp_path)
    assert cfg.model.visual_codebook.cosine is False and cfg.model.geometric_codebook.cosine is False
    assert cfg.model.transformer.motion_tokens is True  # the rest of stage1_cpu stays


def test_no_conf_file_reads_the_old_side_channel():
    readers = [p for p in CONF.rglob("*.yaml") if "anti_collapse" in p.read_text()]
    assert not readers, readers


def test_a_typo_in_a_recipe_key_names_it(tmp_path):
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException, match="recipe.cosine_code"):
        compose_config(["recipe.cosine_code=true"], tmp_path=tmp_path)
    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    text = (conf / "recipe" / "stage1_cpu.yaml").read_text().replace("\ncosine_codes:", "\ncosine_code:")
    (conf / "recipe" / "stage1_typo.yaml").write_text(text)
    with pytest.raises(ConfigCompositionException, match=r"(?s)cosine_code.*not in 'Stage1Recipe'"):
        compose_config(["recipe=stage1_typo"], tmp_path=tmp_path, conf_dir=conf)


def test_a_recipe_missing_a_switch_fails_when_read(tmp_path):
    from omegaconf.errors import InterpolationToMissingValueError

    conf = tmp_path / "conf"
    shutil.copytree(CONF, conf)
    text = (conf / "recipe" / "stage1_paper.yaml").read_text()
    (conf / "recipe" / "stage1_short.yaml").write_text(re.sub(r"\nmotion_tokens:[^\n]*", "", text))
    cfg = compose_config(["recipe=stage1_short"], tmp_path=tmp_path, conf_dir=conf)
    assert OmegaConf.is_missing(cfg.recipe, "motion_tokens")  # the schema's MISSING: no silent default
    with pytest.raises(InterpolationToMissingValueError, match=r"recipe\.motion_tokens"):
        _ = cfg.model.transformer.motion_tokens
