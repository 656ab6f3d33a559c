"""Resume is exact: 6 uninterrupted training steps equal 4 steps + `ckpt_path=last` for 2 more — the same
final weights and the same logged losses at steps 5-6, not only the step counter — and the same seed twice gives
the same metrics.json numbers.

The tiny corpus has more training pairs than 6 batches, so the checkpoint at step 4 lies in the middle of an epoch:
the resumed run must continue the epoch's draw where it stopped (Lightning alone restarts the epoch's iteration from
its first batch) and the on-device point draws from the generator state they had (both in
`GalaDataModule.state_dict`). Measured before that fix: the resumed steps 5-6 logged losses 0.1646 and 0.1601
instead of 0.2629 and 0.1496, and 106 of 132 state_dict tensors differed (by up to 2.7e-3); with the sampler skip
alone and the generator restarted from its seed, step 5 logged 0.2808 (106 tensors still differed).
Codebook restarts are on at every step (dead-code threshold 1), so the resumed steps draw replacement codes: they
come from each quantiser's own generator, whose state the checkpoint carries. Measured before that (the draws came
from the global torch RNG, which no checkpoint holds): 108 of 132 tensors differed after the resume.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import torch

from gala_testing import compose_config
from gala_exp import tasks


def _overrides(data_dir: Path, *extra: str) -> list[str]:
    # A checkpoint every 2 steps: at step 4 (where the resume starts) and at step 6 (last.ckpt holds the final
    # weights of both runs). Validation at steps 2, 4, 6 (one batch), and a loss row in the CSV for every step.
    return ["experiment=stage1", "model=gala", f"paths.data_dir={data_dir}", "data.mini_scale=tiny",
            "data.batch_size=4", "data.num_workers=0", "data.num_points=64", "data.image_size=[48,48]",
            "torch_threads=1", "model.transformer.depth=1", "trainer.max_steps=6", "trainer.val_check_interval=2",
            "trainer.limit_val_batches=1", "trainer.log_every_n_steps=1",
            "callbacks.model_checkpoint.every_n_train_steps=2",
            # every unused code restarts at every step, so steps 5-6 draw replacement codes after the resume
            "model.visual_codebook.dead_code_threshold=1", "model.geometric_codebook.dead_code_threshold=1", *extra]


def _run(data_dir: Path, run_root: Path, *extra: str) -> Path:
    cfg = compose_config(_overrides(data_dir, *extra), tmp_path=run_root)
    tasks.main(cfg)
    return Path(cfg.paths.output_dir)


def _train_losses(out: Path) -> dict[int, float]:
    """CSV step (0-based: row k is training step k + 1) -> logged `train/loss`."""
    rows = csv.DictReader((out / "csv" / "metrics.csv").open())
    return {int(r["step"]): float(r["train/loss"]) for r in rows if r.get("train/loss")}


def _final(out: Path) -> dict:
    return torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)


def _numbers(out: Path) -> dict[str, float]:
    return json.loads((out / "metrics.json").read_text())["metrics"]


def test_four_steps_plus_resume_for_two_equal_six_steps_and_a_seed_repeats(tiny_data_dir, tmp_path):
    whole = _run(tiny_data_dir, tmp_path / "whole")
    again = _run(tiny_data_dir, tmp_path / "again")
    _run(tiny_data_dir, tmp_path / "resumed", "trainer.max_steps=4")
    resumed = _run(tiny_data_dir, tmp_path / "resumed", "ckpt_path=last")  # the same run directory

    a, b = _final(whole), _final(resumed)
    assert a["global_step"] == b["global_step"] == 6
    assert a["state_dict"].keys() == b["state_dict"].keys()
    # Exact equality, no tolerance: the same ops on the same inputs in the same order on one machine and thread.
    differ = [k for k, v in a["state_dict"].items() if not torch.equal(v, b["state_dict"][k])]
    assert not differ, f"{len(differ)} of {len(a['state_dict'])} tensors differ after the resume, e.g. {differ[:5]}"

    # metrics.csv of the resumed run directory holds every step: the 4 logged before the resume (Lightning's
    # CSVLogger deleted them) and the 2 after, equal to the uninterrupted run's
    la, lb = _train_losses(whole), _train_losses(resumed)
    assert sorted(la) == sorted(lb) == list(range(6))
    assert la == lb, (la, lb)

    # metrics.json: the final train and val numbers of the resumed run and of a repeat with the same seed
    ref = _numbers(whole)
    for other in (_numbers(resumed), _numbers(again)):
        assert {k: v for k, v in other.items() if k != "global_step"} == \
            {k: v for k, v in ref.items() if k != "global_step"}
    assert all(torch.equal(v, _final(again)["state_dict"][k]) for k, v in a["state_dict"].items())

