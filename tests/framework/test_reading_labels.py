"""What the "exact" stage-1 recipe switches on beyond Tables VI/VII is labelled a *reading* where it is set.

experiment=stage1_paper pins Table VI (tests/framework/test_stage1_paper.py), but the appendix does not give every
value the model needs: the visual backbone of stage 1, the codebooks' dead-code restart and data-dependent init,
what the point decoder reads. A key of conf/recipe/stage1_paper.yaml or conf/codebook/vq.yaml is therefore one of
  - a table value: its comment cites Table VI or Table VII;
  - off (false / null / 0 under experiment=stage1_paper: the paper's plain model), or a parameter of an off switch;
  - a *reading*: its comment says so.
Anything else is a mechanism the paper does not describe, presented as if it did. The comments are read from the YAML
text (a key's own line and the indented comment lines under it); the values from the composed experiment.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from gala_testing import compose_config

CONF = Path(__file__).resolve().parents[2] / "conf"
TABLE = re.compile(r"Table VII?\b")
READING = "*reading*"
# A parameter that only acts when its switch is on: off with it.
PARAMETER_OF = {"ema_decay": "ema", "entropy_temperature": "entropy_weight"}
NOT_A_SETTING = {"_target_", "defaults"}


def key_comments(path: Path) -> dict[str, str]:
    """{top-level key: its comment text}: the ``# ...`` after the value and every indented comment line below it."""
    comments: dict[str, str] = {}
    key = None
    for line in path.read_text().splitlines():
        if m := re.match(r"^([A-Za-z_][\w]*):(.*)$", line):
            key = m.group(1)
            comments[key] = m.group(2).split(" #", 1)[1] if " #" in m.group(2) else ""
        elif key is not None and re.match(r"^\s+#", line):
            comments[key] += " " + line.strip().lstrip("#")
        elif not line.startswith(" "):
            key = None  # a header comment or a blank line ends the key's comment
    return comments


def is_off(value) -> bool:
    return value is None or value is False or (isinstance(value, (int, float)) and not isinstance(value, bool)
                                               and value == 0)


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    cfg = compose_config(["experiment=stage1_paper", "model=gala"], tmp_path=tmp_path_factory.mktemp("paper"))
    OmegaConf.resolve(cfg)
    return cfg


def unlabelled(comments: dict[str, str], values: dict) -> dict[str, object]:
    bad = {}
    for key, comment in comments.items():
        if key in NOT_A_SETTING or TABLE.search(comment) or READING in comment:
            continue
        switch = PARAMETER_OF.get(key)
        if is_off(values[key]) or (switch is not None and is_off(values[switch])):
            continue
        bad[key] = values[key]
    return bad


def test_every_recipe_switch_is_a_table_value_off_or_a_labelled_reading(paper):
    comments = key_comments(CONF / "recipe" / "stage1_paper.yaml")
    assert set(comments) - NOT_A_SETTING == set(paper.recipe)  # the parser saw every key
    assert unlabelled(comments, OmegaConf.to_container(paper.recipe)) == {}


@pytest.mark.parametrize("codebook", ["visual_codebook", "geometric_codebook"])
def test_every_codebook_key_is_a_table_value_off_or_a_labelled_reading(paper, codebook):
    comments = key_comments(CONF / "codebook" / "vq.yaml")
    values = OmegaConf.to_container(paper.model[codebook])
    assert set(comments) == set(values)
    assert unlabelled(comments, values) == {}
    # the two the recipe names: on in the "exact" recipe, and labelled
    assert values["restart"] is True and values["init_from_data"] is True
    assert READING in comments["restart"] and READING in comments["init_from_data"]


def test_dinov2_is_a_reading_for_stage_1_not_app_e_b(paper):
    """App. E-b's frozen visual encoder (Table VII: "Tune visual encoder: No") is the stage-2 VLA's."""
    assert paper.model.visual_encoder._target_.endswith("DINOv2")
    for path in (CONF / "encoder" / "visual" / "dinov2.yaml", CONF / "experiment" / "stage1_paper.yaml"):
        text = path.read_text()
        dinov2 = [line for line in text.splitlines() if "DINOv2" in line or "dinov2" in line]
        assert dinov2 and READING in text, path
        assert not re.search(r"App\. E-b: the visual encoder is frozen", text), path
    comments = key_comments(CONF / "encoder" / "visual" / "dinov2.yaml")
    assert READING in comments["frozen"]


def test_the_parser_reads_continuation_comments(tmp_path):
    f = tmp_path / "x.yaml"
    f.write_text("# header\na: 1   # first\n     # second\nb: ${x}  # *reading*\n\nc: [1, 2]\n")
    assert key_comments(f) == {"a": " first  second", "b": " *reading*", "c": ""}
