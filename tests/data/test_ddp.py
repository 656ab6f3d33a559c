"""Two-process CPU DDP (gloo, Lightning `ddp_spawn`): the DataModule's samplers shard by rank, and Lightning keeps them.

Each rank records the (dataset, episode, frame) of every batch it trained and validated on. The reference is the
single-process draw of the same DataModule: training rank r must see positions r, r+2, ... of that epoch's global
sequence (so the two ranks take disjoint positions that together cover the epoch, and epoch 1 is a new draw), and
the two validation shares must be disjoint and cover every validation pair once. Lightning's default
`use_distributed_sampler=True` is left on: were the sampler wrapped again, the sequences would not match.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import pytorch_lightning as pl
import torch

from gala_exp.synth.sample_datasets import make_human_v30
from gala_exp.data.datamodule import GalaDataModule

EPOCHS = 2
SAMPLES = 24  # per epoch over both ranks: 12 per rank, 3 batches of 4


class Recorder(pl.LightningModule):
    """Trains one scalar on the batch's point clouds; records what each rank saw."""

    def __init__(self, out_dir: str) -> None:
        super().__init__()
        self.out_dir = out_dir
        self.w = torch.nn.Parameter(torch.zeros(()))
        self.seen = {"train": [], "val": []}

    def _record(self, split: str, batch) -> None:
        ids = zip(batch["dataset"].tolist(), batch["episode"].tolist(), batch["frame"].tolist())
        self.seen[split].append([self.current_epoch, [list(x) for x in ids]])

    def training_step(self, batch, batch_idx):
        assert batch["points"].shape[-2:] == (64, 3)  # the on-device geometry ran before the step
        self._record("train", batch)
        return (self.w - batch["points"].mean()) ** 2

    def validation_step(self, batch, batch_idx):
        self._record("val", batch)

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)

    def on_fit_end(self) -> None:
        (Path(self.out_dir) / f"rank{self.global_rank}.json").write_text(json.dumps(self.seen))


def make_dm(roots) -> GalaDataModule:
    # Two human sources (no robot model to build in each process: the test stays fast), unequal on purpose.
    sources = {name: {"embodiment": "human_hand", "root": str(root), "cameras": {"observation.images.ego": 0}}
               for name, root in roots.items()}
    return GalaDataModule(sources, num_views=1, image_size=(16, 16), num_points=64, batch_size=4, num_workers=0,
                          goal_offset_s=0.5, min_val_episodes=1, samples_per_epoch=SAMPLES, seed=3)


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    root = tmp_path_factory.mktemp("ddp_corpus")
    return {"human_a": make_human_v30(root / "a", episodes=3, length=30).root,
            "human_b": make_human_v30(root / "b", episodes=4, length=26, seed=1).root}


def test_two_rank_ddp_shards_disjointly_and_covers_the_epoch(roots, tmp_path):
    trainer = pl.Trainer(accelerator="cpu", devices=2, strategy="ddp_spawn", max_epochs=EPOCHS, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         num_sanity_val_steps=0, default_root_dir=str(tmp_path))
    trainer.fit(Recorder(str(tmp_path)), datamodule=make_dm(roots))
    seen = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]

    ref = make_dm(roots)
    ref.setup()
    for epoch in range(EPOCHS):
        sampler = ref.train_sampler()  # one process: the whole epoch's draw
        sampler.set_epoch(epoch)
        draw = [tuple(ref.datasets["train"].locate(i)[:2]) + (ref.datasets["train"].locate(i)[2],)
                for i in sampler.global_indices()[:SAMPLES].tolist()]
        for r in range(2):
            got = [tuple(x) for e, ids in seen[r]["train"] if e == epoch for x in ids]
            assert got == draw[r::2], (epoch, r)
    assert [x for e, ids in seen[0]["train"] if e == 0 for x in ids] != \
        [x for e, ids in seen[0]["train"] if e == 1 for x in ids]  # set_epoch reached the sampler

    every_val = {(s, int(ep), int(t)) for s, idx in enumerate(ref.indices["val"]) for ep, t, _ in idx.as_arrays()}
    for epoch in range(EPOCHS):
        shares = [{tuple(x) for e, ids in seen[r]["val"] if e == epoch for x in ids} for r in range(2)]
        assert not shares[0] & shares[1]
        assert shares[0] | shares[1] == every_val
