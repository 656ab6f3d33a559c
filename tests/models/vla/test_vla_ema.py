"""Weight averaging of a stage-2 run (`callbacks.ema` of experiment=stage2_dart400_sim_bank1_ema, Lightning's
WeightAveraging with torch's foreach EMA, built from that config with its decay swapped): the checkpoint's state_dict
is the exponential moving average of the weights the optimiser produced — checked against the closed form
e_1 = w_1, e_k = d e_(k-1) + (1 - d) w_k over the recorded trajectory — its current_model_state is the last raw
weights, validation in between swaps the average in and back out without disturbing the training, and the
evaluation loads either by name."""

from __future__ import annotations

import hydra
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_testing import compose_config  # noqa: E402

DECAY = 0.8  # a short horizon, so that 6 steps leave the average far from both the first and the last weights


def _trainable(module) -> dict[str, torch.Tensor]:
    """A float64 copy of ``module``'s trainable weights."""
    return {n: p.detach().double().clone() for n, p in module.named_parameters() if p.requires_grad}


def _recipe_ema(tmp_path):
    """The averaging callback of the recipe's config, with DECAY for its 0.999."""
    cfg = compose_config(["experiment=stage2_dart400_sim_bank1_ema"], tmp_path=tmp_path / "recipe")
    node = cfg.callbacks.ema
    assert node.multi_avg_fn.decay == 0.999
    node.multi_avg_fn.decay = DECAY
    return hydra.utils.instantiate(node)


@pytest.fixture(scope="module")
def none_cfg(tmp_path_factory):
    return compose_config(["model=vla", "model/tokenizer=none"], tmp_path=tmp_path_factory.mktemp("vla_ema"))


def test_the_checkpoint_holds_the_closed_form_average_and_the_raw_weights(none_cfg, tmp_path, one_thread):
    import pytorch_lightning as pl
    from pytorch_lightning.callbacks import Callback, ModelCheckpoint
    from test_vla_data import make_dm

    from gala_exp.models.factory import load_checkpoint
    from gala_exp.synth.sample_datasets import make_gr1_v20

    gr1 = make_gr1_v20(tmp_path / "ds", episodes=4, length=40, image_hw=(64, 64))
    dm = make_dm(gr1)
    torch.manual_seed(0)
    module = hydra.utils.instantiate(none_cfg.model).train()
    steps: list[dict[str, torch.Tensor]] = []  # the weights after every optimiser step

    seen: dict[str, list] = {"validated": [], "after": []}

    class Record(Callback):
        def on_train_batch_end(self, trainer, pl_module, *args):
            steps.append(_trainable(pl_module))

        def on_validation_batch_start(self, trainer, pl_module, *args):  # what validation evaluates
            seen["validated"].append(_trainable(pl_module))

        def on_validation_end(self, trainer, pl_module):  # what training goes on from
            seen["after"].append(_trainable(pl_module))

    ckpt_dir = tmp_path / "ckpt"
    trainer = pl.Trainer(max_steps=6, accelerator="cpu", logger=False, enable_progress_bar=False,
                         enable_model_summary=False, default_root_dir=tmp_path, limit_val_batches=1,
                         val_check_interval=3, num_sanity_val_steps=0,
                         callbacks=[Record(), _recipe_ema(tmp_path),
                                    ModelCheckpoint(dirpath=ckpt_dir, filename="last", every_n_train_steps=6)])
    trainer.fit(module, datamodule=dm)
    assert len(steps) == 6
    names = list(steps[0])
    moved = [n for n in names if not torch.equal(steps[0][n], steps[-1][n])]
    assert len(moved) > len(names) // 2  # the optimiser moved most tensors: the average is not trivially the raw

    ema = {n: w.clone() for n, w in steps[0].items()}  # the first update copies
    for step in steps[1:]:
        for n in names:
            ema[n] = DECAY * ema[n] + (1.0 - DECAY) * step[n]

    # validation at step 3 saw the average of steps 1-3, and training went on from the raw step-3 weights
    ema3 = {n: w.clone() for n, w in steps[0].items()}
    for step in steps[1:3]:
        for n in names:
            ema3[n] = DECAY * ema3[n] + (1.0 - DECAY) * step[n]
    assert len(seen["validated"]) >= 1 and len(seen["after"]) == 2  # validations at steps 3 and 6
    for n in moved:
        torch.testing.assert_close(seen["validated"][0][n], ema3[n], rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(seen["after"][0][n], steps[2][n], rtol=0, atol=0)

    state = torch.load(ckpt_dir / "last.ckpt", map_location="cpu", weights_only=False)
    assert state["global_step"] == 6
    for n in moved:
        torch.testing.assert_close(state["state_dict"][n].double(), ema[n], rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(state["current_model_state"][n].double(), steps[-1][n], rtol=0, atol=0)
    gap = max((ema[n] - steps[-1][n]).abs().max().item() for n in moved)
    assert gap > 1e-4  # the two weight sets differ where the test can see it

    averaged = load_checkpoint(ckpt_dir / "last.ckpt", none_cfg.model)
    raw = load_checkpoint(ckpt_dir / "last.ckpt", none_cfg.model, weights="current_model_state")
    n = moved[0]
    torch.testing.assert_close(dict(averaged.named_parameters())[n].detach().double(), ema[n], rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(dict(raw.named_parameters())[n].detach().double(), steps[-1][n], rtol=0, atol=0)
    # after the fit the in-memory module carries the average (what a run hands on)
    torch.testing.assert_close(dict(module.named_parameters())[n].detach().double(), ema[n], rtol=1e-5, atol=1e-6)


def test_a_checkpoint_without_averaging_refuses_the_raw_weights_by_name(none_cfg, tmp_path, one_thread):
    from gala_exp.models.factory import load_checkpoint

    torch.manual_seed(0)
    module = hydra.utils.instantiate(none_cfg.model)
    torch.save({"state_dict": module.state_dict(), "global_step": 0}, tmp_path / "plain.ckpt")
    with pytest.raises(KeyError, match="no 'current_model_state'.*callbacks.ema"):
        load_checkpoint(tmp_path / "plain.ckpt", none_cfg.model, weights="current_model_state")
    with pytest.raises(ValueError, match="weights='average'"):
        load_checkpoint(tmp_path / "plain.ckpt", none_cfg.model, weights="average")
