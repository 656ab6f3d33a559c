"""Only the bridge rows of the embedding train under a distributed strategy (Table VII: "tune bridge embedding";
docs/design.md §10). Lightning refuses ``strategy=fsdp`` on CPU, so this runs the tiny VLA with 2 CPU processes
(gloo, ``ddp_spawn``): the mask is applied to the gradient the optimiser reads (``on_before_optimizer_step``), after
the strategy has reduced it, so the same code path serves FSDP's sharded views (their index arithmetic is tested
in test_vla_bridge.py).

Per rank, a callback records the embedding gradient as the strategy left it (callbacks' ``on_before_optimizer_step``
runs before the module's, which masks it) and the embedding after the step; AdamW runs with weight decay 0.1, so
the embedding's no-decay group (``param_groups``) is what keeps the frozen rows bit-identical too.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import pytest
import pytorch_lightning as pl
import torch

pytestmark = [pytest.mark.filterwarnings("ignore::UserWarning"),
              pytest.mark.filterwarnings("ignore::DeprecationWarning")]

# the exact trainable set (Table VII): the LLM (embedding rows: the bridge ones only), the merger, the action model,
# the image-type embedding and the bridge heads; the vision blocks and patch embedding stay frozen
TRAINABLE_PREFIXES = ("model.backbone.eagle_model.language_model.", "model.backbone.eagle_model.visual.merger.",
                      "model.action_head.", "model.image_type_embedding.", "model.bridge_ce_predictors.")
EMB = "model.backbone.eagle_model.language_model.embed_tokens.weight"


class _Record(pl.Callback):
    def __init__(self, out: str) -> None:
        self.out = out
        self.rec: dict = {}

    def on_fit_start(self, trainer, pl_module) -> None:
        self.rec["before"] = {n: p.detach().clone() for n, p in pl_module.named_parameters()}
        opt = trainer.optimizers[0]
        emb = pl_module.model.embedding_weight
        self.rec["emb_decay"] = [g["weight_decay"] for g in opt.param_groups if any(p is emb for p in g["params"])]

    def on_before_optimizer_step(self, trainer, pl_module, optimizer) -> None:
        if "grad" not in self.rec:
            self.rec["grad"] = pl_module.model.embedding_weight.grad.detach().clone()

    def on_fit_end(self, trainer, pl_module) -> None:
        self.rec["after"] = {n: p.detach().clone() for n, p in pl_module.named_parameters()}
        self.rec["rows"] = pl_module.model.bridge_rows
        torch.save(self.rec, Path(self.out) / f"rank{trainer.global_rank}_of{trainer.world_size}.pt")


def test_two_ranks_train_the_bridge_rows_and_nothing_else_of_the_embedding(tiny_cfg, batch_factory, tmp_path):
    cfg = tiny_cfg.copy()
    cfg.model.optimizer.weight_decay = 0.1  # decay on, so the no-decay group is what is tested
    cfg.model.optimizer.lr = 1e-3
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    batches = [batch_factory(2, seed=s) for s in range(2)]  # rank r takes batch r (Lightning's distributed sampler)
    trainer = pl.Trainer(accelerator="cpu", devices=2, strategy="ddp_spawn", max_steps=1, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                         num_sanity_val_steps=0, limit_val_batches=0, callbacks=[_Record(str(tmp_path))],
                         default_root_dir=str(tmp_path))
    trainer.fit(module, train_dataloaders=torch.utils.data.DataLoader(batches, batch_size=None))
    ranks = [torch.load(tmp_path / f"rank{r}_of2.pt") for r in range(2)]
    start, end = ranks[0]["rows"]
    V = ranks[0]["before"][EMB].shape[0]
    assert end - start == 8 and end <= V
    for rec in ranks:
        before, after = rec["before"], rec["after"]
        trainable = {n for n in before if not torch.equal(before[n], after[n])}
        # every parameter that moved is in the Table VII set, and (but for the frozen-by-construction pad row and
        # rows no prompt used) the set moved
        assert trainable <= {n for n in before if n.startswith(TRAINABLE_PREFIXES)}
        assert not any(n.startswith(("model.backbone.eagle_model.visual.blocks.",
                                     "model.backbone.eagle_model.visual.patch_embed.")) for n in trainable)
        assert {"model.action_head.model.proj_out_2.weight", EMB,
                "model.backbone.eagle_model.visual.merger.mlp.0.weight"} <= trainable
        # the strategy's gradient reached rows outside the bridge (the prompt's tokens): the mask had work to do
        grad = rec["grad"]
        assert bool((grad[:start].abs().sum(1) > 0).sum() > 10)
        # after the step: every frozen row bit-identical, every bridge row changed
        assert torch.equal(after[EMB][:start], before[EMB][:start]) and torch.equal(after[EMB][end:], before[EMB][end:])
        assert bool((after[EMB][start:end] != before[EMB][start:end]).any(1).all())
        # the embedding sits in a group of its own without decay (with decay 0.1 the frozen rows would shrink)
        assert rec["emb_decay"] == [0.0]
    # DDP kept the ranks in step
    for n in ranks[0]["after"]:
        assert torch.equal(ranks[0]["after"][n], ranks[1]["after"][n]), n
