"""DDP is equivalent: the real stage-1 model (GALA at `experiment=stage1`, depth 1, 48x48 views) trained
by Lightning with 2 CPU processes (gloo, `ddp_spawn`) at batch B gives the same loss and the same gradients as one
process at batch 2B over the same samples.

How the code weights things (why the batches are built as they are):
- Every training loss term is a *masked mean per rank* (the visual error over valid views, Chamfer over valid
  hands, the codebook terms over valid latents), and DDP averages the ranks' gradients. The mean of two per-rank
  means is the global masked mean only when the ranks hold equal valid counts, so the training test gives both
  ranks the same number of valid views and hands (rank r takes samples r, r + 2, ...: a sampler that shards by
  itself, as the project's do, since Lightning shuffles the training loaders it shards) and turns the codebooks'
  restarts and data-dependent init off (they replace codes from the batch, which is not the same batch in the two runs).
- Codebook restarts and data-dependent init are drawn on rank 0 and broadcast, and usage counts are all-reduced
  (`VectorQuantizer`), so the codebooks agree across ranks: a separate test turns both on (dead-code threshold 1, so
  codes restart within 3 steps), feeds the ranks different data, and compares the two ranks' codebooks.
- Validation: the latent diagnostics (`val/{visual,chamfer}_{pred,copy}`) are torchmetrics means, all-reduced as
  (sum, count), so they equal the single-process value even when the ranks hold *unequal* valid counts (the test
  makes them unequal); `val/loss` and its terms are logged with `sync_dist` and the batch size: a mean of per-batch
  masked means weighted by batch size, the same with 1 or 2 processes only for equal batches (stated, not hidden:
  the loss is compared only where its counts are equal). `*_shuffled` uses a fresh random derangement per batch
  and is not compared.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import pytorch_lightning as pl
import torch
from hydra.utils import instantiate
from torch.utils.data import DataLoader, Dataset, Sampler

from gala_exp.data.datamodule import GalaDataModule
from gala_testing import compose_config

pytestmark = [pytest.mark.filterwarnings("ignore::UserWarning"), pytest.mark.filterwarnings("ignore::DeprecationWarning")]

B = 4          # per rank; the single process takes 2B
PER_TENSOR_RTOL = 5e-4  # a tensor's largest gradient difference / its own largest gradient (measured worst:
                        # 3.4e-5, a decoder bias)
FLOOR = 1e-3   # tensors with gradients below FLOOR x the largest anywhere are compared at that scale
S = 48         # view size
N = 64         # points per hand


def _model(restarts: bool, tmp_path: Path):
    over = ["experiment=stage1", "model=gala", "model.transformer.depth=1", f"data.num_points={N}",
            f"data.image_size=[{S},{S}]"]
    for cb in ("visual_codebook", "geometric_codebook"):
        over += [f"model.{cb}.restart={restarts}", f"model.{cb}.init_from_data={restarts}"]
        if restarts:
            over.append(f"model.{cb}.dead_code_threshold=1")
    cfg = compose_config(over, tmp_path=tmp_path)
    torch.manual_seed(0)
    return instantiate(cfg.model)


def _samples(n: int, seed: int, view_valid, hand_valid) -> list[dict]:
    """n samples of the docs/design.md §3 batch; `view_valid(i) -> (V,) bools`, `hand_valid(i) -> (2, 2) bools`."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for i in range(n):
        start = torch.randn(2, N, 3, generator=g) * 0.05
        goal = start + torch.randn(2, 1, 3, generator=g) * 0.02 + torch.randn(2, N, 3, generator=g) * 0.005
        out.append({"image": torch.randint(0, 256, (2, 2, 3, S, S), generator=g, dtype=torch.uint8),
                    "image_mask": torch.tensor(view_valid(i)),
                    "points": torch.stack([start, goal]),  # (2 frames, 2 hands, N, 3)
                    "points_mask": torch.tensor(hand_valid(i)),
                    "episode": torch.tensor(i), "dataset": torch.tensor(0)})
    return out


class _List(Dataset):
    def __init__(self, items: list[dict]) -> None:
        self.items = items

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> dict:
        return self.items[i]


class _RankSlice(Sampler):
    """Rank r of R takes samples r, r + R, ... in order (read from torch.distributed when iterated). Lightning
    shuffles every training loader it shards itself (`DistributedSampler(shuffle=True)`, seeded by `PL_GLOBAL_SEED`),
    which would deal the valid counts to the ranks by chance (it did: the test passed with seed 0 and failed with the
    seed an earlier test in the same process had set); like the project's own samplers, this one shards by itself."""

    def __init__(self, n: int) -> None:
        self.n = n

    def _rank(self) -> tuple[int, int]:
        dist = torch.distributed
        return (dist.get_world_size(), dist.get_rank()) if dist.is_available() and dist.is_initialized() else (1, 0)

    def __iter__(self):
        world, rank = self._rank()
        return iter(range(rank, self.n, world))

    def __len__(self) -> int:
        world, rank = self._rank()
        return len(range(rank, self.n, world))


def _loader(data: list[dict], batch_size: int) -> DataLoader:
    return DataLoader(_List(data), batch_size=batch_size, sampler=_RankSlice(len(data)))


class _Record(pl.Callback):
    """Writes, per rank, the gradients after the first backward (DDP has all-reduced them by then), the first
    step's logged loss, and the codebooks at the end of fit / the metrics at the end of validation."""

    def __init__(self, out: str) -> None:
        self.out = out
        self.grads: dict[str, torch.Tensor] | None = None
        self.loss: float | None = None

    def on_after_backward(self, trainer, pl_module) -> None:
        if self.grads is None:
            self.grads = {k: p.grad.detach().clone() for k, p in pl_module.named_parameters() if p.grad is not None}

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if self.loss is None:
            self.loss = float(outputs["loss"].detach())

    def on_fit_end(self, trainer, pl_module) -> None:
        torch.save({"grads": self.grads, "loss": self.loss,
                    "codebooks": {k: v.detach().clone() for k, v in pl_module.state_dict().items()
                                  if "codebook" in k},
                    "restarted": float(trainer.callback_metrics.get("train/codebook/visual/restarted", -1))},
                   Path(self.out) / f"fit_rank{trainer.global_rank}_of{trainer.world_size}.pt")

    def on_validation_end(self, trainer, pl_module) -> None:
        metrics = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("val/")}
        (Path(self.out) / f"val_rank{trainer.global_rank}_of{trainer.world_size}.json").write_text(json.dumps(metrics))


def _trainer(devices: int, out: Path, steps: int = 1) -> pl.Trainer:
    kw = {"strategy": "ddp_spawn"} if devices > 1 else {}
    return pl.Trainer(accelerator="cpu", devices=devices, max_steps=steps, logger=False, enable_checkpointing=False,
                      enable_progress_bar=False, enable_model_summary=False, num_sanity_val_steps=0,
                      limit_val_batches=0, callbacks=[_Record(str(out))], default_root_dir=str(out),
                      use_distributed_sampler=False, **kw)


# Equal valid counts per rank: samples (0, 1) lack the left hand's pair, (4, 5) the right one's, (2, 3) the second
# view; rank 0 takes 0, 2, 4, 6 and rank 1 takes 1, 3, 5, 7: one of each on each rank.
def _views_equal(i):
    return [True, i not in (2, 3)]


def _hands_equal(i):
    return [[i not in (0, 1), i not in (4, 5)]] * 2


def test_two_processes_at_b_give_the_loss_and_gradients_of_one_at_2b(tmp_path):
    data = _samples(2 * B, 0, _views_equal, _hands_equal)
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    _trainer(1, one).fit(_model(False, tmp_path), _loader(data, 2 * B))
    _trainer(2, two).fit(_model(False, tmp_path), _loader(data, B))

    ref = torch.load(one / "fit_rank0_of1.pt")
    ranks = [torch.load(two / f"fit_rank{r}_of2.pt") for r in range(2)]
    # the loss: the single process's masked mean is the mean of the two ranks' (equal counts)
    assert sum(r["loss"] for r in ranks) / 2 == pytest.approx(ref["loss"], rel=1e-5)
    assert ranks[0]["loss"] != pytest.approx(ranks[1]["loss"], rel=1e-3)  # the ranks did see different data
    # every gradient (all-reduced by DDP: the same on both ranks) equals the 2B gradient
    assert ref["grads"].keys() == ranks[0]["grads"].keys() == ranks[1]["grads"].keys()
    assert len(ref["grads"]) > 20
    # float tolerance, per tensor: the two runs sum in a different order, so each tensor's difference is compared
    # with that tensor's own size; a tensor whose true gradient is ~0 (a bias the loss is symmetric in) differs by
    # rounding only, so its scale is floored at FLOOR x the largest gradient anywhere
    overall = max(float(g.abs().max()) for g in ref["grads"].values())
    worst = {}
    for name, g in ref["grads"].items():
        torch.testing.assert_close(ranks[0]["grads"][name], ranks[1]["grads"][name], rtol=0, atol=0)
        scale = max(float(g.abs().max()), FLOOR * overall)
        worst[name] = float((ranks[0]["grads"][name] - g).abs().max()) / scale
    print("worst gradient differences / the tensor's largest gradient:",
          sorted(worst.items(), key=lambda kv: -kv[1])[:3])
    assert max(worst.values()) < PER_TENSOR_RTOL, sorted(worst.items(), key=lambda kv: -kv[1])[:3]
    # the bound separates rounding from another objective: one rank's half alone moves the gradient by far more
    half = tmp_path / "half"
    half.mkdir()
    _trainer(1, half).fit(_model(False, tmp_path), _loader(data[0::2], B))
    alone = torch.load(half / "fit_rank0_of1.pt")["grads"]
    assert max(float((alone[k] - g).abs().max()) for k, g in ref["grads"].items()) / overall > 1e-2
    # per tensor: with half the data, many tensors move 100x past the per-tensor bound
    moved = [float((alone[k] - g).abs().max()) / max(float(g.abs().max()), FLOOR * overall) > 100 * PER_TENSOR_RTOL
             for k, g in ref["grads"].items()]
    assert sum(moved) > 0.25 * len(moved), (sum(moved), len(moved))


def test_codebook_restarts_and_data_init_agree_across_ranks(tmp_path):
    # different data on the two ranks (rank r takes samples r, r + 2, ...), restarts every step a code is unused
    data = _samples(6 * B, 1, lambda i: [True, True], lambda i: [[True, True]] * 2)
    _trainer(2, tmp_path, steps=3).fit(_model(True, tmp_path), _loader(data, B))
    ranks = [torch.load(tmp_path / f"fit_rank{r}_of2.pt") for r in range(2)]
    books = ranks[0]["codebooks"]
    assert {"visual_codebook.codebook", "geometric_codebook.codebook", "visual_codebook.initialized"} <= books.keys()
    assert bool(books["visual_codebook.initialized"]) and bool(books["geometric_codebook.initialized"])
    for key, value in books.items():
        assert torch.equal(value, ranks[1]["codebooks"][key]), f"{key} differs between the ranks"
    # and the init really came from the data (not the seeded random init both ranks share anyway)
    fresh = _model(True, tmp_path).state_dict()
    assert not torch.allclose(fresh["visual_codebook.codebook"], books["visual_codebook.codebook"])


def test_validation_metrics_are_reduced_with_their_counts(tmp_path):
    # unequal valid counts per rank: rank 0 (even samples) holds every left hand, rank 1 (odd) only half of them
    data = _samples(4 * B, 2, lambda i: [True, i % 2 == 0],
                    lambda i: [[i % 2 == 0 or i % 4 == 1, True]] * 2)
    model = _model(False, tmp_path)
    one, two = tmp_path / "one", tmp_path / "two"
    one.mkdir(), two.mkdir()
    for devices, out, bs in ((1, one, 2 * B), (2, two, B)):
        trainer = pl.Trainer(accelerator="cpu", devices=devices, logger=False, enable_checkpointing=False,
                             enable_progress_bar=False, enable_model_summary=False, callbacks=[_Record(str(out))],
                             default_root_dir=str(out), **({"strategy": "ddp_spawn"} if devices > 1 else {}))
        trainer.validate(model, DataLoader(_List(data), batch_size=bs, shuffle=False), verbose=False)
    ref = json.loads((one / "val_rank0_of1.json").read_text())
    ranks = [json.loads((two / f"val_rank{r}_of2.json").read_text()) for r in range(2)]
    keys = [k for k in ref if k.endswith(("_pred", "_copy")) and "/codebook/" not in k]
    assert {"val/visual_pred", "val/visual_copy", "val/chamfer_pred", "val/chamfer_copy"} <= set(keys)
    for k in keys:
        assert ranks[0][k] == pytest.approx(ranks[1][k], rel=1e-6), k  # synced: every rank logs the global value
        assert ranks[0][k] == pytest.approx(ref[k], rel=1e-5), k
    # the counts matter: the plain mean of the two ranks' own values is not the global value
    local = []
    for r in range(2):
        out = tmp_path / f"local{r}"
        out.mkdir()
        pl.Trainer(accelerator="cpu", devices=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                   enable_model_summary=False, callbacks=[_Record(str(out))], default_root_dir=str(out)).validate(
            model, DataLoader(_List(data[r::2]), batch_size=B, shuffle=False), verbose=False)
        local.append(json.loads((out / "val_rank0_of1.json").read_text()))
    for k in ("val/chamfer_pred", "val/chamfer_copy"):
        assert (local[0][k] + local[1][k]) / 2 != pytest.approx(ref[k], rel=1e-3), k


class _AsRank(GalaDataModule):
    """The real datamodule, told in a single process that it is rank ``rank`` of ``world``: its samplers then deal
    this process exactly the batch that rank gets under DDP."""

    def __init__(self, *args, as_rank: tuple[int, int] | None = None, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.as_rank = as_rank

    def _world(self) -> tuple[int, int]:
        return self.as_rank if self.as_rank is not None else super()._world()


def _datamodule(roots: dict, batch_size: int, as_rank: tuple[int, int] | None = None) -> GalaDataModule:
    sources = {name: {"embodiment": "human_hand", "root": str(root), "cameras": {"observation.images.ego": 0}}
               for name, root in roots.items()}
    return _AsRank(sources, num_views=2, image_size=(S, S), num_points=N, batch_size=batch_size, num_workers=0,
                   goal_offset_s=0.5, min_val_episodes=1, samples_per_epoch=4 * B, seed=3, as_rank=as_rank)


def test_two_processes_through_the_datamodule_average_the_ranks_gradients(tmp_path):
    """The default-suite DDP case through GalaDataModule (its samplers, collate, frame decoding and on-device
    geometry; Lightning's distributed sampler left on, as in training): the DDP gradient of 2 ranks equals the mean
    of the gradients one process computes on each rank's batch — the datamodule told which rank it is, so it deals
    the same pairs, decodes the same frames and draws the same clouds (the training draws come from a generator
    seeded per rank). Each rank's loss is that single process's loss. Unequal valid counts are fine here: DDP
    averages the ranks' own masked means, and so does the reference."""
    from gala_exp.synth.sample_datasets import make_human_v30

    roots = {"human_a": make_human_v30(tmp_path / "a", episodes=3, length=30).root,
             "human_b": make_human_v30(tmp_path / "b", episodes=4, length=26, seed=1).root}

    def fit(devices: int, name: str, as_rank=None) -> list[dict]:
        out = tmp_path / name
        out.mkdir()
        kw = {"strategy": "ddp_spawn"} if devices > 1 else {}
        trainer = pl.Trainer(accelerator="cpu", devices=devices, max_steps=1, logger=False,
                             enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
                             num_sanity_val_steps=0, limit_val_batches=0, callbacks=[_Record(str(out))],
                             default_root_dir=str(out), **kw)
        trainer.fit(_model(False, tmp_path), datamodule=_datamodule(roots, B, as_rank))
        return [torch.load(out / f"fit_rank{r}_of{devices}.pt") for r in range(devices)]

    ranks = fit(2, "ddp")
    alone = [fit(1, f"as_rank{r}", (2, r))[0] for r in range(2)]
    for r in range(2):
        assert ranks[r]["loss"] == pytest.approx(alone[r]["loss"], rel=1e-5), r
    assert alone[0]["loss"] != pytest.approx(alone[1]["loss"], rel=1e-3)  # the ranks held different pairs
    ref = {k: (alone[0]["grads"][k] + alone[1]["grads"][k]) / 2 for k in alone[0]["grads"]}
    assert ref.keys() == ranks[0]["grads"].keys() and len(ref) > 20
    overall = max(float(g.abs().max()) for g in ref.values())
    worst = {}
    for name, g in ref.items():
        torch.testing.assert_close(ranks[0]["grads"][name], ranks[1]["grads"][name], rtol=0, atol=0)
        worst[name] = float((ranks[0]["grads"][name] - g).abs().max()) / max(float(g.abs().max()), FLOOR * overall)
    assert max(worst.values()) < PER_TENSOR_RTOL, sorted(worst.items(), key=lambda kv: -kv[1])[:3]
    # the bound separates rounding from another objective: one rank's gradient alone is far from the mean
    off = {k: float((alone[0]["grads"][k] - g).abs().max()) / max(float(g.abs().max()), FLOOR * overall)
           for k, g in ref.items()}
    assert sum(v > 100 * PER_TENSOR_RTOL for v in off.values()) > 0.25 * len(off)
