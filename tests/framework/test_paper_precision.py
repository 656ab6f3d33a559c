"""The paper configs keep fp32 master weights and compute in bf16 (Tables VI/VII, docs/design.md §10).

In bf16, 0.02 + 5e-5 rounds back to 0.02 (bf16 has 8 significant bits: the spacing at 0.02 is 2^-13 ~ 1.2e-4),
so a model whose parameters are *stored* in bf16 does not move under AdamW at Table VII's learning rate, whatever
Lightning's ``bf16-mixed`` does around the forward. The test runs one real Lightning step with the experiment's
own ``trainer.precision``, optimiser and learning rate on a parameter stored in the dtype the experiment gives its
model's weights, and asserts that a weight of magnitude 0.02 changes.
"""

from __future__ import annotations

import pytest
import pytorch_lightning as pl
import torch
from hydra.utils import instantiate
from torch import nn

from gala_testing import compose_config

pytestmark = [pytest.mark.filterwarnings("ignore::UserWarning")]

WEIGHT = 0.02


class _OneWeight(pl.LightningModule):
    """A (4, 4) linear layer, every weight WEIGHT, stored in ``dtype``; the optimiser is the experiment's own."""

    def __init__(self, dtype: torch.dtype, optimizer) -> None:
        super().__init__()
        self.layer = nn.Linear(4, 4, bias=False)
        with torch.no_grad():
            self.layer.weight.fill_(WEIGHT)
        self.layer.to(dtype)
        self._optimizer = optimizer

    def training_step(self, batch, batch_idx):
        (x,) = batch
        return self.layer(x.to(self.layer.weight.dtype)).float().pow(2).mean()

    def configure_optimizers(self):
        return self._optimizer([{"params": list(self.parameters())}])


def _one_step(precision: str, dtype: torch.dtype, optimizer) -> tuple[torch.Tensor, torch.Tensor]:
    """-> the weight as stored before and after one step (fp32 copies)."""
    torch.manual_seed(0)
    module = _OneWeight(dtype, optimizer)
    before = module.layer.weight.detach().float().clone()
    data = torch.utils.data.TensorDataset(torch.randn(8, 4))
    trainer = pl.Trainer(accelerator="cpu", devices=1, precision=precision, max_steps=1, logger=False,
                         enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, torch.utils.data.DataLoader(data, batch_size=8))
    return before, module.layer.weight.detach().float()


def _moves(cfg, dtype: torch.dtype) -> bool:
    before, after = _one_step(str(cfg.trainer.precision), dtype, instantiate(cfg.model.optimizer))
    assert torch.allclose(before, torch.full_like(before, WEIGHT), rtol=1e-2)
    return bool((after != before).all())


def test_the_check_discriminates(tmp_path):
    """The control: at lr 5e-5 a bf16-stored weight of 0.02 stays 0.02 under bf16-mixed, an fp32 one moves."""
    cfg = compose_config(["experiment=stage2_paper"], tmp_path=tmp_path)
    assert cfg.trainer.precision == "bf16-mixed" and cfg.model.optimizer.lr == pytest.approx(5e-5)
    assert not _moves(cfg, torch.bfloat16)
    assert _moves(cfg, torch.float32)


@pytest.mark.parametrize("experiment", ["stage2_paper", "stage2_paper_multi"])
def test_stage2_paper_keeps_fp32_masters(tmp_path, experiment):
    cfg = compose_config([f"experiment={experiment}"], tmp_path=tmp_path)
    assert "bf16" in str(cfg.trainer.precision)  # bf16 compute
    dtype = getattr(torch, cfg.model.backbone.dtype)  # the dtype the backbone's weights are loaded in
    assert _moves(cfg, dtype), (f"experiment={experiment}: model.backbone.dtype={cfg.model.backbone.dtype} under "
                                f"precision={cfg.trainer.precision}: one AdamW step at lr {cfg.model.optimizer.lr} "
                                f"leaves a weight of {WEIGHT} unchanged")


def test_the_paper_backbone_loads_what_the_config_says(tmp_path):
    """The dtype key is what reaches from_pretrained: a pretrained backbone from a saved directory comes back in
    fp32 at the paper backbone's default (the tiny sizes stand in for the 3B's)."""
    from transformers import Qwen2_5_VLModel

    from gala_exp.models.vla.backbone import QwenVLBackbone

    paper = compose_config(["experiment=stage2_paper"], tmp_path=tmp_path / "p")
    tiny = compose_config(["experiment=stage2_base"], tmp_path=tmp_path / "t").model.backbone
    bb = QwenVLBackbone(tiny.text, tiny.vision)
    directory = tmp_path / "qwen"
    bb.eagle_model.save_pretrained(directory)
    from gala_exp.models.vla.tokenizer import tiny_tokenizer

    tiny_tokenizer().save_pretrained(str(directory))
    loaded = QwenVLBackbone(tiny.text, tiny.vision, pretrained=True, path=directory, dtype=paper.model.backbone.dtype)
    assert isinstance(loaded.eagle_model, Qwen2_5_VLModel)
    assert {p.dtype for p in loaded.parameters()} == {torch.float32}


def test_stage1_paper_keeps_fp32_masters(tmp_path):
    """Stage 1 (Table VI: bf16 mixed, AdamW 1e-4): the model the config builds holds fp32 parameters (built on
    the meta device with a random DINOv2, so no weights are read), and such a parameter moves in one step."""
    cfg = compose_config(["experiment=stage1_paper", "model.visual_encoder.random_init=true",
                          "model.visual_encoder.weights=null"], tmp_path=tmp_path)
    assert "bf16" in str(cfg.trainer.precision)
    with torch.device("meta"):
        model = instantiate(cfg.model)
    dtypes = {p.dtype for p in model.parameters()}
    assert dtypes == {torch.float32}, dtypes
    assert _moves(cfg, torch.float32)


def test_mixed_precision_refuses_bf16_trainable_weights():
    from gala_exp.models.precision import check_fp32_masters

    fp32, bf16 = nn.Linear(2, 2), nn.Linear(2, 2).to(torch.bfloat16)
    check_fp32_masters(fp32, "bf16-mixed")
    check_fp32_masters(bf16, "bf16-true")  # low-precision storage asked for on purpose
    check_fp32_masters(bf16.requires_grad_(False), "bf16-mixed")  # frozen: nothing to update
    with pytest.raises(ValueError, match="model.backbone.dtype=float32"):
        check_fp32_masters(bf16.requires_grad_(True), "bf16-mixed")
