"""The house redesign keeps behaviour: every resolved value of the five models under the default, stage1,
stage1_paper and zoo_publish experiments equals the golden files written before it (tests/artifacts/golden_configs,
from commit 6eec5d8), up to the renames listed here and nowhere else.

A rename is a moved node or a moved `_target_`: the value a run reads is the same, only its address changed."""

from __future__ import annotations

import json
import sys

import pytest

from gala_exp.trainer import native_bf16_precision
from gala_testing import REPO

sys.path.insert(0, str(REPO / "tests" / "artifacts" / "golden_configs"))
import make_golden  # noqa: E402

# Dotted config keys that existed before the redesign and are gone now (their values live under a new key, which
# NEW_KEYS names), and keys that are new. Each entry says where the old value went.
OLD_KEYS_GONE: dict[str, str] = {
    # experiment=stage1's side channel, read through `${oc.select:anti_collapse.<key>,default}`: the same switches are
    # the recipe group now (conf/recipe/stage1_cpu.yaml), read as `${recipe.<key>}`; the values the model nodes
    # read are compared above as before.
    "anti_collapse": "recipe",
}
NEW_KEYS: dict[str, str] = {
    # the recipe group (conf/recipe/), in every run: stage1_paper by default, stage1_cpu under experiment=stage1
    "recipe": "anti_collapse's switches, with the paper's values where anti_collapse was absent",
    # stage 1's post-fit latent checks, hard-coded in train.fit before, are a callback the stage config chooses
    # (gala_exp.config.schemas.StageConfig.callbacks; stage1: gala_exp.callbacks.CollapseChecks)
    "stage.callbacks": "the stage's own callbacks, instantiated by the fit task",
    # the datamodule builds keypoints_in_start (and runs the arm FK) only for a model that reads them;
    # every data config reads it from the model, `${oc.select:model.geometry.keypoint_frame,own}`
    "data.keypoint_frame": "new: the hand-motion variant's keypoint frame, mirrored for the datamodule",
    # the optional decoded-frame cache (gala_exp.data.frame_cache); on in data=mini, off elsewhere
    "data.frame_cache": "decode + resize every frame once into a uint8 memmap (the decode path's values)",
    "data.frame_cache_dir": "where the frame caches live",
    # the demonstrations stage 2 reads (data=sim_demos), undisturbed by default; stage2_dart points it elsewhere
    "paths.sim_demos": "where the embedded suite's demonstrations are read from",
    # how a robot frame draws its N of the bank: uniform (the stream before, the default) or stratified
    "data.robot_draw": "the robot clouds' per-frame draw, uniform as before by default",
}
# Values a later change set on purpose, per experiment: dotted key -> (the value now, why). The value's own test
# is elsewhere (tests/framework/test_precision.py checks the precision against the kernel's CPU flags).
VALUES_CHANGED: dict[str, dict[str, tuple]] = {
    "stage1": {
        # Table VI's precision on a CPU with bf16 instructions, fp32 elsewhere as before; zoo_publish keeps
        # 32-true (its golden value, compared unchanged)
        "trainer.precision": (native_bf16_precision, "bf16-mixed where the CPU has bf16 instructions"),
    },
}
# `_target_` strings (and any other string value) that moved: old -> new.
TARGETS_MOVED: dict[str, str] = {
    # the Hydra tasks, one module each under gala_exp/tasks
    "gala_exp.train.fit": "gala_exp.tasks.fit.fit",
    "gala_exp.zoo.publish_task": "gala_exp.tasks.publish.publish",
    "gala_exp.eval.evaluate.evaluate": "gala_exp.tasks.eval.evaluate",
    "gala_exp.eval.probe_task.probe": "gala_exp.tasks.probe.probe",
    "gala_exp.eval.viz.show_embodiments": "gala_exp.tasks.show_embodiments.show_embodiments",
    # after the redesign: Lightning's CSVLogger deleted metrics.csv on `ckpt_path=last`; the subclass
    # keeps the rows before the resume (same arguments, same file otherwise)
    "pytorch_lightning.loggers.CSVLogger": "gala_exp.loggers.ResumableCSVLogger",
}


def _drop(tree: dict, dotted: str) -> None:
    node = tree
    *parents, leaf = dotted.split(".")
    for p in parents:
        node = node.get(p) if isinstance(node, dict) else None
        if node is None:
            return
    if isinstance(node, dict):
        node.pop(leaf, None)


def _rename_strings(value):
    if isinstance(value, dict):
        return {k: _rename_strings(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rename_strings(v) for v in value]
    if isinstance(value, str):
        return TARGETS_MOVED.get(value, value)
    return value


def _diff(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            where = f"{path}.{k}" if path else k
            if k not in a:
                out.append(f"{where}: new key (value {b[k]!r})")
            elif k not in b:
                out.append(f"{where}: missing (golden value {a[k]!r})")
            else:
                out += _diff(a[k], b[k], where)
        return out
    return [] if a == b else [f"{path}: golden {a!r} != now {b!r}"]


CASES = [(e, m) for e in make_golden.EXPERIMENTS for m in make_golden.MODELS]


@pytest.mark.parametrize(("experiment", "model"), CASES, ids=[f"{e}-{m}" for e, m in CASES])
def test_resolved_config_matches_golden(experiment, model):
    golden = json.loads(make_golden.path_of(experiment, model).read_text())
    now = make_golden.resolved(experiment, model)
    for key in OLD_KEYS_GONE:
        _drop(golden, key)
    for key in NEW_KEYS:
        _drop(now, key)
    golden = _rename_strings(golden)
    for dotted, (expected, _why) in VALUES_CHANGED.get(experiment, {}).items():
        *parents, leaf = dotted.split(".")
        g, n = golden, now
        for k in parents:
            g, n = g[k], n[k]
        assert n[leaf] == expected(), f"{dotted}: {n[leaf]!r}, expected {expected()!r}"
        g[leaf] = n[leaf]
    diffs = _diff(golden, now)
    assert not diffs, f"{' '.join(make_golden.overrides(experiment, model))}: " + "; ".join(diffs[:20])
