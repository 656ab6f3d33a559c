"""App. E-b's validation (docs/design.md §10): the 1% split every 200 steps, a separate 0.1% denoised split (seed
42) evaluated every 10,000 steps, and each evaluation a fixed number of samples in total whatever the number of
ranks (10 batches of 32). The cadence is a config value: experiment=stage2_base (CPU) keeps the denoised error at every
validation on its one split."""

from __future__ import annotations

import json
from pathlib import Path

import hydra
import numpy as np
import pytest
import pytorch_lightning as pl
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.data.sampler import SequentialPairSampler
from gala_exp.data.splits import split_episodes
from gala_exp.synth.sample_datasets import make_gr1_v20
from gala_testing import compose_config

pytestmark = [pytest.mark.filterwarnings("ignore::UserWarning"),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]


def test_the_paper_configs_read_app_eb_and_the_cpu_run_keeps_its_own(tmp_path):
    for e in ("stage2_paper", "stage2_paper_multi"):
        cfg = compose_config([f"experiment={e}"], tmp_path=tmp_path / e)
        assert cfg.data.val_fraction == 0.01 and cfg.data.denoised_fraction == 0.001 and cfg.data.split_seed == 42
        assert cfg.trainer.val_check_interval == 200 and cfg.model.denoised_validation_every == 10000
        assert cfg.data.eval_samples == 10 * 32 and cfg.trainer.limit_val_batches == 1.0  # in total, not per rank
    cpu = compose_config(["experiment=stage2_base"], tmp_path=tmp_path / "cpu")
    assert cpu.model.denoised_validation_every is None and not cpu.data.get("denoised_fraction")


class _Table:
    """The split reads a table's episode ids only (``episode_index``)."""

    def __init__(self, n: int) -> None:
        self.name, self.num_episodes, self.episode_index = "t", n, np.arange(n)


def test_the_denoised_split_is_a_further_disjoint_share_and_leaves_the_1pc_split_alone():
    for n in (150, 2000, 10_000):
        t = _Table(n)
        plain = split_episodes(t, 0.01, 42)
        both = split_episodes(t, 0.01, 42, denoised_fraction=0.001)
        assert np.array_equal(plain["val"], both["val"])  # the 1% split does not move
        den = both["denoised"]
        assert len(den) == max(1, int(np.floor(0.001 * n + 0.5)))
        parts = [set(both[k].tolist()) for k in ("train", "val", "denoised")]
        assert sum(map(len, parts)) == n and set.union(*parts) == set(range(n))  # disjoint, covering
        assert set(both["train"].tolist()) == set(plain["train"].tolist()) - set(den.tolist())
        assert np.array_equal(split_episodes(t, 0.01, 42, denoised_fraction=0.001)["denoised"], den)  # seeded
        if n >= 2000:
            assert not np.array_equal(split_episodes(t, 0.01, 43, denoised_fraction=0.001)["denoised"], den)
    with pytest.raises(ValueError, match="denoised_fraction"):
        split_episodes(_Table(10), 0.01, 42, denoised_fraction=1.5)


def test_an_evaluation_draws_the_same_samples_in_total_for_any_rank_count():
    from gala_exp.data.pairs import PairIndex

    class Pairs(PairIndex):  # n pairs of one source (the sampler reads the count and the table's name)
        def __init__(self, n):
            self.n = n
            self.table = type("T", (), {"name": "s"})()

        def __len__(self):
            return self.n

    sources = [Pairs(600), Pairs(400)]
    order = np.random.default_rng(42).permutation(1000)  # the independent reference: the seeded order's head
    want = set(order[:320].tolist())
    for world in (1, 2, 3, 8):
        ranks = [SequentialPairSampler(sources, num_replicas=world, rank=r, shuffle_seed=42, max_total=320)
                 for r in range(world)]
        got = [s.indices().tolist() for s in ranks]
        assert sum(len(g) for g in got) == 320 and set().union(*map(set, got)) == want, world
        assert max(len(g) for g in got) - min(len(g) for g in got) <= 1
    full = SequentialPairSampler(sources, num_replicas=1, rank=0, shuffle_seed=42)
    assert np.array_equal(full.indices(), order)  # without a cap: every pair, the order unchanged


class _Record(pl.Callback):
    def __init__(self, out: str) -> None:
        self.out, self.rows, self.seen = out, [], {}

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0) -> None:
        key = f"{trainer.global_step}/{dataloader_idx}"
        self.seen[key] = self.seen.get(key, 0) + int(batch["state"].shape[0])

    def on_validation_end(self, trainer, pl_module) -> None:
        self.rows.append({"step": int(trainer.global_step),
                          "keys": sorted(k for k in trainer.callback_metrics if k.startswith("val/"))})

    def on_fit_end(self, trainer, pl_module) -> None:
        dm = trainer.datamodule
        (Path(self.out) / f"rank{trainer.global_rank}.json").write_text(json.dumps(
            {"rows": self.rows, "seen": self.seen,
             "splits": {k: v.tolist() for k, v in dm.splits["gr1"].items()}}))


def test_two_ranks_validate_a_fixed_total_and_the_denoised_split_on_its_cadence(tmp_path):
    from gala_exp.data.datamodule import GalaDataModule

    gr1 = make_gr1_v20(tmp_path / "ds", episodes=8, length=40, image_hw=(64, 64))
    src = {"gr1": {"embodiment": "gr1_fourier", "root": str(gr1.root), "cameras": {"ego_view": 0},
                   "state_groups": ORDER, "action_groups": ORDER}}
    dm = GalaDataModule(src, stage="stage2", image_size=(64, 64), num_views=1, num_points=256, batch_size=4,
                        num_workers=0, state_dim=29, action_dim=29, goal_offset_s=0.4, val_fraction=0.25,
                        min_val_episodes=1, denoised_fraction=0.1, eval_samples=10, augment=None, seed=0,
                        stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}})
    cfg = compose_config(["model=vla", "model.denoised_validation_every=2"], tmp_path=tmp_path / "cfg")
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    out = tmp_path / "out"
    out.mkdir()
    trainer = pl.Trainer(accelerator="cpu", devices=2, strategy="ddp_spawn", max_steps=2, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         val_check_interval=1, check_val_every_n_epoch=None, num_sanity_val_steps=0,
                         callbacks=[_Record(str(out))], default_root_dir=str(tmp_path))
    trainer.fit(module, datamodule=dm)
    ranks = [json.loads((out / f"rank{r}.json").read_text()) for r in range(2)]
    splits = ranks[0]["splits"]
    assert set(splits) == {"train", "val", "denoised"} and len(splits["denoised"]) == 1
    assert not set(splits["denoised"]) & (set(splits["val"]) | set(splits["train"]))
    for step in (1, 2):
        for loader in (0, 1):
            seen = [r["seen"][f"{step}/{loader}"] for r in ranks]
            assert seen == [5, 5], (step, loader, seen)  # 10 samples in total over the 2 ranks
    for r in ranks:
        by_step = {row["step"]: set(row["keys"]) for row in r["rows"]}
        assert "val/loss" in by_step[1] and "val/bridge_accuracy" in by_step[1]
        assert not any("dataloader_idx" in k for k in by_step[1] | by_step[2])
        assert "val/denoised_action_mse" not in by_step[1]  # step 1: not a multiple of 2
        assert {"val/denoised_action_mse", "val/baseline_mean_action_mse"} <= by_step[2]
