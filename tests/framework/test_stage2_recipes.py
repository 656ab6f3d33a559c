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


def test_the_multi_embodiment_recipe_is_stage2_with_the_mini_corpus_through_the_bridge(tmp_path):
    """experiment=stage2_multi: experiment=stage2's sources plus the mini corpus's four, each without actions
    (the bridge alone), full-frame cameras uncropped, Table VII's rule for several embodiments (batch and steps
    doubled, the cosine decay over the doubled steps); everything else is the recipe's. experiment=app_c_sim_multi
    runs App. C's job on it for GALA and GALA w/o PC."""
    from omegaconf import OmegaConf as OC

    multi = compose_config(["experiment=stage2_multi"], tmp_path=tmp_path / "multi")
    recipe = compose_config(["experiment=stage2"], tmp_path=tmp_path / "recipe")
    assert multi.data.batch_size == 2 * recipe.data.batch_size == 64
    assert multi.trainer.max_steps == 2 * recipe.trainer.max_steps == 12000 == multi.model.scheduler.T_max
    assert multi.stage.multi_embodiment is True
    extra = {k: v for k, v in multi.data.sources.items() if k not in recipe.data.sources}
    assert sorted(extra) == ["mini_gr1", "mini_human", "mini_inspire", "mini_robotiq"]
    assert all(v.actions is False for v in extra.values())
    assert {v.embodiment for v in extra.values()} == {"human_hand", "robotiq_2f85", "gr1_fourier", "inspire"}
    for name, src in recipe.data.sources.items():  # the demonstrations as the recipe reads them
        assert OC.to_container(multi.data.sources[name]) == OC.to_container(src)
    video = multi.data.stage2.video_by_embodiment
    assert set(video) == {"human_hand", "robotiq_2f85", "inspire"}  # GR-1's frames (sim and mini) are letterboxed
    assert OC.to_container(multi.model) == OC.to_container(recipe.model)  # the same model (T_max follows the steps)
    dm = hydra.utils.instantiate(multi.data)
    assert [c.actions for c in dm.source_configs].count(False) == 4
    sweep = compose_config(["experiment=app_c_sim_multi"], tmp_path=tmp_path / "sweep", return_hydra_config=True)
    assert sweep.hydra.sweeper.params["model/tokenizer"].split(",") == ["gala_sim", "gala_wo_pc_sim"]
    assert sweep.hydra.sweep.dir.endswith("app_c_sim_multi/sweep") and sweep.evaluator.episodes == 50
    job = compose_config(["experiment=app_c_sim_multi", "model/tokenizer=gala_wo_pc_sim"], tmp_path=tmp_path / "job")
    for key in ("data", "trainer", "stage"):
        assert OC.to_container(job[key]) == OC.to_container(multi[key]), key
    assert job.task._target_.endswith("stage2_sim.run") and job.model.stage1.name == "gala_wo_pc.sim"
