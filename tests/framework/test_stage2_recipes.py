"""The embedded stage-2 recipes instantiate as their files say: the screened recipe trains the vision tower under
a cosine schedule over its steps with 112-px frames and relative chunks; the privileged controls (at the screening
recipe and at experiment=stage2) add the environment state to a 35-d state, and no other recipe does; the DART
recipes read the disturbed demonstrations; all keep every checkpoint for the learning curve."""

from __future__ import annotations

import hydra
import pytest
import torch

pytest.importorskip("transformers")

from gala_testing import compose_config  # noqa: E402


@pytest.mark.parametrize("name", ["stage2_screen", "stage2_screen_privileged", "stage2_dart", "stage2_dart400",
                                  "stage2_dart400_sim", "stage2_dart400_sim_bank1",
                                  "stage2_dart400_sim_bank1_ema", "stage2_dart600_sim", "stage2",
                                  "stage2_privileged"])
def test_the_embedded_stage2_recipes_instantiate(name, tmp_path):
    cfg = compose_config([f"experiment={name}"], tmp_path=tmp_path)
    assert cfg.data.stage2.video.size == 112 and cfg.data.stage2.relative_actions is True
    assert cfg.callbacks.model_checkpoint.save_top_k == -1 and cfg.trainer.max_steps == 6000
    assert cfg.data.batch_size == 32 and cfg.torch_threads == 2 and cfg.trainer.limit_val_batches == 4
    head = cfg.model.action_head
    assert head.hidden_size == head.input_embedding_dim == head.num_heads * head.head_dim == 128
    if name.endswith("_privileged"):
        assert cfg.data.privileged_key == "observation.environment_state" and cfg.data.state_dim == 35
    else:
        assert cfg.data.get("privileged_key") is None
    roots = [src.root.rsplit("/", 2) for src in cfg.data.sources.values()]
    if name.startswith("stage2_dart400"):  # two disturbed sets, each task once in each, every second start frame
        assert sorted(r[-2] for r in roots) == ["sim_demos_dart"] * 4 + ["sim_demos_dart_seed1"] * 4
        assert sorted(r[-1] for r in roots) == sorted(2 * [r[-1] for r in roots[:4]]) and cfg.data.stride == 2
        assert cfg.data.weighting == "uniform"  # eight sources, two per task: uniform over the tasks
    elif name in ("stage2_dart600_sim", "stage2", "stage2_privileged"):  # three disturbed sets, every third frame
        assert sorted(r[-2] for r in roots) == (["sim_demos_dart"] * 4 + ["sim_demos_dart_seed1"] * 4
                                                + ["sim_demos_dart_seed2"] * 4)
        assert sorted(r[-1] for r in roots) == sorted(3 * [r[-1] for r in roots[:4]]) and cfg.data.stride == 3
        assert cfg.data.weighting == "uniform"
    else:
        want = "sim_demos_dart" if name == "stage2_dart" else "sim_demos"
        assert {r[-2] for r in roots} == {want}  # the demonstrations read
    # the bridge's tokenizer: gala.sim (trained with the simulator's frames) for the _sim recipe, else gala.mini
    assert cfg.model.stage1.name == ("gala.sim" if "_sim" in name or name in ("stage2", "stage2_privileged")
                                     else "gala.mini")
    assert cfg.data.bank_oversample == (1 if "_bank1" in name else 4)  # a fixed per-link sample, or resampled
    ema = cfg.callbacks.get("ema")  # the averaged weights: only the _ema recipe
    assert (ema.multi_avg_fn.decay == 0.999 and ema._target_.endswith("WeightAveraging")) if name.endswith("_ema") \
        else ema is None
    dm = hydra.utils.instantiate(cfg.data)
    assert dm.stage2_config["relative_actions"] is True
    module = hydra.utils.instantiate(cfg.model)
    assert module.model.action_head.action_encoder.width == 128
    # the recipe that succeeds samples its chunks from x_0 = 0; the screens sampled from noise, as the released code
    want = 0.0 if name in ("stage2_dart600_sim", "stage2", "stage2_privileged") else 1.0
    assert module.model.action_head.inference_noise_scale == cfg.model.action_head.inference_noise_scale == want
    assert module.prefill_cache  # every pair's codes before the first step
    visual = [p for n, p in module.model.backbone.named_parameters() if ".visual." in f".{n}"]
    assert visual and all(p.requires_grad for p in visual)  # the vision tower trains
    opt = module.configure_optimizers()
    sched = opt["lr_scheduler"]["scheduler"]
    assert isinstance(sched, torch.optim.lr_scheduler.CosineAnnealingLR) and sched.T_max == 6000
    assert opt["lr_scheduler"]["interval"] == "step"
    assert str(module.code_cache.path).startswith(str(tmp_path))
