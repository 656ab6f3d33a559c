"""Stage 2 measured and shipped: the offline evaluator against brute-force baselines, the released-layout directory
as a module, the VLA fingerprint, a zoo entry of a VLA, the App. C task at a tiny scale."""

from __future__ import annotations

import json
import math
from pathlib import Path

import hydra
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.synth.sample_datasets import make_gr1_v20  # noqa: E402

from gala_exp import zoo  # noqa: E402
from gala_exp.eval.vla_offline import VLAOfflineEvaluator  # noqa: E402
from gala_exp.zoo import fingerprint as fp  # noqa: E402
from gala_testing import compose_config  # noqa: E402

ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]


@pytest.fixture(scope="module")
def gr1(tmp_path_factory):
    return make_gr1_v20(tmp_path_factory.mktemp("vla_eval_gr1") / "ds", episodes=4, length=40, image_hw=(64, 64))


def data_overrides(gr1) -> list[str]:
    src = (f"{{gr1: {{embodiment: gr1_fourier, root: '{gr1.root}', cameras: {{ego_view: 0}}, "
           f"state_groups: [{', '.join(ORDER)}], action_groups: [{', '.join(ORDER)}]}}}}")
    return ["data=sim_demos", "~data.sources", f"+data.sources={src}", "data.image_size=[64,64]",
            "data.batch_size=4", "data.num_workers=0", "data.persistent_workers=false", "data.goal_offset_s=0.4",
            "data.val_fraction=0.25", "data.augment=null", "data.frame_cache=false"]


@pytest.fixture(scope="module")
def trained(gr1, tmp_path_factory):
    """The tiny VLA after 3 Lightning steps on the fixture (its statistics in its metadata) and the run config."""
    import pytorch_lightning as pl

    tmp = tmp_path_factory.mktemp("vla_eval_fit")
    cfg = compose_config(["experiment=stage2_base", *data_overrides(gr1)], tmp_path=tmp)
    torch.manual_seed(0)
    module = hydra.utils.instantiate(cfg.model)
    dm = hydra.utils.instantiate(cfg.data)
    trainer = pl.Trainer(max_steps=3, accelerator="cpu", logger=False, enable_checkpointing=False,
                         enable_progress_bar=False, enable_model_summary=False, default_root_dir=tmp,
                         limit_val_batches=0, num_sanity_val_steps=0)
    trainer.fit(module, datamodule=dm)
    return module.eval(), cfg


def test_offline_evaluator_against_brute_force_baselines(trained, tmp_path, one_thread):
    module, cfg = trained
    cfg = OmegaConf.merge(cfg, {"paths": {"output_dir": str(tmp_path)}})
    out = VLAOfflineEvaluator(max_batches=2, figure_samples=2)(model=module, cfg=cfg)
    # brute force: the same batches, built independently with the model's statistics
    dm = hydra.utils.instantiate(OmegaConf.merge(cfg.data, {"num_workers": 0, "persistent_workers": False}))
    dm.load_stage2_metadata(module.model.metadata)
    dm.setup("validate")
    sq_mean = sq_copy = sq_pred = n = 0.0
    for i, raw in enumerate(dm.val_dataloader()):
        if i >= 2:
            break
        b = dm.make_geometry(raw, train=False)
        m = b["action_mask"] & b["has_action"][:, None, None]
        sq_mean += float((b["action"][m] ** 2).sum())
        sq_copy += float(((b["copy_action"] - b["action"])[m] ** 2).sum())
        pred = module.predict_action(b, generator=torch.Generator().manual_seed(10_000 + i))
        sq_pred += float(((pred - b["action"])[m] ** 2).sum())
        n += int(m.sum())
    assert out["action_entries"] == n
    assert out["baseline_mean_action_mse"] == pytest.approx(sq_mean / n, rel=1e-6)
    assert out["baseline_copy_state_mse"] == pytest.approx(sq_copy / n, rel=1e-6)
    assert out["denoised_action_mse"] == pytest.approx(sq_pred / n, rel=1e-5)
    for k in ORDER:
        assert math.isfinite(out[f"action_rmse_rad/{k}"])
    assert 0 <= out["bridge_chance_accuracy"] <= out["bridge_majority_accuracy"] <= 1
    assert 0 <= out["bridge_accuracy"] <= 1
    png = tmp_path / "action_chunks.png"
    assert png.is_file() and png.stat().st_size > 10_000


def test_offline_evaluator_refuses_a_stage1_model_and_stage1_data(trained, tmp_path):
    module, cfg = trained
    with pytest.raises(TypeError, match="stage-2 VLAModule"):
        VLAOfflineEvaluator()(model=torch.nn.Linear(2, 2), cfg=cfg)
    mini = compose_config(["experiment=stage1"], tmp_path=tmp_path)
    with pytest.raises(ValueError, match="stage-2 data config"):
        VLAOfflineEvaluator()(model=module, cfg=mini)


def test_a_released_layout_directory_is_a_policy_module(trained, tmp_path, one_thread):
    from gala_exp.policies.vla import load_vla_module
    from gala_exp.models.vla.module import VLAModule

    module, cfg = trained
    dm = hydra.utils.instantiate(OmegaConf.merge(cfg.data, {"num_workers": 0, "persistent_workers": False}))
    dm.load_stage2_metadata(module.model.metadata)
    dm.setup("validate")
    b = dm.make_geometry(next(iter(dm.val_dataloader())), train=False)
    module.save_pretrained(tmp_path / "released")
    again = load_vla_module(tmp_path / "released")
    assert isinstance(again, VLAModule) and again.model.metadata == module.model.metadata
    noise = torch.randn(b["state"].shape[0], 16, 128, generator=torch.Generator().manual_seed(3))
    assert torch.equal(module.predict_action(b, noise=noise), again.predict_action(b, noise=noise))


def test_vla_fingerprint_reproduces_and_catches_a_nudged_weight(trained, one_thread):
    module, cfg = trained
    dm = hydra.utils.instantiate(OmegaConf.merge(cfg.data, {"num_workers": 0, "persistent_workers": False}))
    dm.load_stage2_metadata(module.model.metadata)
    dm.setup("validate")
    pool = dm.make_geometry(next(iter(dm.val_dataloader())), train=False)
    tensors, meta = fp.make(module, pool, samples=4)  # capped at VLA_SAMPLES
    inputs = {k[len(fp.INPUT):]: v for k, v in tensors.items() if k.startswith(fp.INPUT)}
    stored = {k[len(fp.OUTPUT):]: v for k, v in tensors.items() if k.startswith(fp.OUTPUT)}
    assert set(fp.VLA_INPUTS) <= set(inputs) and stored["vla/actions"].shape == (fp.VLA_SAMPLES, 16, 128)
    assert json.loads(meta["language"]) == pool["language"][:fp.VLA_SAMPLES]
    measured, margins = fp.measure(module, inputs)
    assert not margins and not fp.compare(stored, measured)
    b = module.model.action_head.action_decoder.layer2.b  # GR1's slot (24) of the decoder's output bias
    with torch.no_grad():
        b[24] += 1e-3
    try:
        bad = fp.compare(stored, fp.measure(module, inputs)[0])
    finally:
        with torch.no_grad():
            b[24] -= 1e-3
    assert any(line.startswith("vla/actions") for line in bad), bad


def test_a_vla_zoo_entry_round_trips_with_its_statistics(trained, tmp_path, one_thread):
    from gala_exp.tasks.publish import stage2_record

    module, cfg = trained
    resolved = OmegaConf.to_container(cfg.model, resolve=True)
    resolved["metadata"] = module.model.metadata
    dm = hydra.utils.instantiate(OmegaConf.merge(cfg.data, {"num_workers": 0, "persistent_workers": False}))
    dm.load_stage2_metadata(module.model.metadata)
    dm.setup("validate")
    pool = dm.make_geometry(next(iter(dm.val_dataloader())), train=False)
    record = stage2_record(cfg.model, module)
    c = zoo.publish(module, name="gala_vla.test", description="t", overrides=["experiment=zoo_publish_vla"],
                    resolved_config=resolved, data={"dataset": "fixture", "seed": 0, "steps": 3, "stage2": record},
                    metrics=[{"name": "denoised_action_mse", "value": 1.0, "evaluator": "vla_offline",
                              "protocol": "p", "seeds": [0], "split": "val"}],
                    zoo_dir=tmp_path, code_version="test", fingerprint=fp.make(module, pool, samples=2))
    gala = zoo.card("gala.mini")
    assert record["tokenizer"] == {"source": "zoo:gala.mini", "sha256": gala.weights.sha256,
                                   "steps": gala.data["steps"], "code_version": gala.code_version}
    assert record["embodiment_ids"] == {"gr1_fourier": 24} and record["visual_tokenizer"] is None
    from gala_exp.models.vla.tokenizer import TINY_BPE_SHA256

    assert record["text_tokenizer"] == {"source": "gala_exp/models/vla/tiny_bpe_768.json", "sha256": TINY_BPE_SHA256}
    assert c.data["stage2"]["text_tokenizer"]["sha256"] == TINY_BPE_SHA256  # on the card
    loaded = zoo.load(c.name, zoo_dir=tmp_path)
    assert loaded.model.metadata == module.model.metadata
    for k, v in module.state_dict().items():
        assert torch.equal(v, loaded.state_dict()[k]), k
    assert zoo.check_fingerprint(c.name, zoo_dir=tmp_path)


def test_app_c_composes_the_five_tokenizers(tmp_path):
    cfg = compose_config(["experiment=app_c"], tmp_path=tmp_path)
    assert cfg.task._target_.endswith("stage2_sim.run") and cfg.offline._target_.endswith("VLAOfflineEvaluator")
    assert cfg.evaluator._target_.endswith("SimEvaluator")
    experiment = OmegaConf.load(Path(__file__).parents[3] / "conf" / "experiment" / "app_c.yaml")
    sweep = experiment.hydra.sweeper.params["model/tokenizer"].split(",")
    assert sweep == ["gala", "gala_wo_pc", "opfa", "metis", "native_kinematics"]
    for method in sweep:
        c = compose_config(["experiment=app_c", f"model/tokenizer={method}"], tmp_path=tmp_path / method)
        assert c.model.stage1.name == f"{method}.mini"
        assert (c.model.visual_stage1 is not None) == (method == "opfa")
        if method == "opfa":
            assert c.model.visual_stage1.name == "gala_wo_pc.mini"


def test_app_c_sim_is_the_recipe_with_each_sim_tokenizer_and_the_no_latent_baseline(tmp_path):
    """experiment=app_c_sim: six rows — the five methods' tokenizers trained with the simulator's frames (entries
    <method>.sim) and no latent actions — each on experiment=stage2's model, data, optimisation and sampling
    exactly, evaluated with App. C's 50 episodes per task."""
    from omegaconf import OmegaConf as OC

    from gala_exp.models import methods

    cfg = compose_config(["experiment=app_c_sim"], tmp_path=tmp_path / "sweep", return_hydra_config=True)
    choices = cfg.hydra.sweeper.params["model/tokenizer"].split(",")
    assert choices == [f"{m}_sim" for m in methods.names()] + ["none"]
    assert cfg.task._target_.endswith("stage2_sim.run") and cfg.evaluator.episodes == 50
    assert cfg.hydra.sweep.dir.endswith("app_c_sim/sweep") and "app_c_table" in cfg.hydra.callbacks
    recipe = compose_config(["experiment=stage2"], tmp_path=tmp_path / "recipe")
    for choice in choices:
        c = compose_config(["experiment=app_c_sim", f"model/tokenizer={choice}"], tmp_path=tmp_path / choice)
        for key in ("data", "stage", "trainer", "callbacks"):
            assert OC.to_container(c[key]) == OC.to_container(recipe[key]), (choice, key)
        model, want = OC.to_container(c.model), OC.to_container(recipe.model)
        for key in ("stage1", "visual_stage1", "latent_actions"):  # the tokenizer is all that differs
            model.pop(key, None), want.pop(key, None)
        assert model == want, choice
        if choice == "none":
            assert c.model.stage1 is None and c.model.latent_actions is False
        else:
            assert c.model.stage1.name == choice.removesuffix("_sim") + ".sim"
            assert (c.model.visual_stage1 is not None) == (choice == "opfa_sim")


def test_app_c_job_trains_measures_offline_and_in_closed_loop(gr1, tmp_path, one_thread, monkeypatch):
    """One App. C job at a tiny scale: 2 training steps on the fixture, the offline evaluator, 2 fake tasks x 1
    episode in closed loop through the trained checkpoint as a policy; then the sweep table over two such jobs."""
    from gala_exp import tasks
    from gala_exp.eval.tables import aggregate, collect, write_table

    monkeypatch.syspath_prepend(str(Path(__file__).parents[2] / "sim"))  # fake_envs
    fake = ["~evaluator.env", "+evaluator.env={_target_: fake_envs.FakeEnvFactory, success_step: 20}",
            "evaluator.tasks=[pnp_a,pnp_b]", "evaluator.episodes=1", "evaluator.max_steps=32",
            "evaluator.workers=0", "evaluator.videos_per_task=0", "evaluator.progress=false"]
    small = ["trainer.max_steps=2", "trainer.val_check_interval=2", "trainer.limit_val_batches=1",
             "offline.max_batches=1", "offline.figure_samples=1", "hydra.mode=RUN"]
    sweep = tmp_path / "sweep"
    for method in ("gala", "gala_wo_pc"):
        job = sweep / method
        cfg = compose_config(["experiment=app_c", f"model/tokenizer={method}", *data_overrides(gr1), *fake, *small],
                             tmp_path=job)
        OmegaConf.update(cfg, "paths.output_dir", str(job))
        (job / ".hydra").mkdir(parents=True, exist_ok=True)
        OmegaConf.save(cfg, job / ".hydra" / "config.yaml")
        (job / ".hydra" / "overrides.yaml").write_text(f"- model/tokenizer={method}\n- seed=42\n")
        metrics = tasks.main(cfg)
        assert metrics["global_step"] == 2 and metrics["episodes"] == 2
        assert metrics["success_rate_mean"] == 1.0  # the fake env succeeds at step 20 whatever the actions
        for k in ("offline/denoised_action_mse", "offline/baseline_mean_action_mse", "offline/bridge_accuracy"):
            assert math.isfinite(metrics[k]), k
        assert (job / "action_chunks.png").is_file() and (job / "sim" / "per_task.md").is_file()
        recorded = json.loads((job / "sim" / "eval_config.json").read_text())["policy"]
        assert recorded["noise_scale"] == 1.0 and recorded["num_steps"] == 4  # stage2_base samples from noise
        trained = metrics
    # fit_from: the last job's checkpoint measured again without training -- the same offline figures, the same
    # checkpoint in closed loop; a run of another seed's recipe is refused
    ckpt = json.loads((job / "metrics.json").read_text())["checkpoint"]

    def no_training(_cfg):
        raise AssertionError("fit_from must not train")

    from gala_exp.tasks import stage2_sim

    monkeypatch.setattr(stage2_sim.fit_task, "fit", no_training)
    reused = tmp_path / "reused"
    cfg = compose_config(["experiment=app_c", "model/tokenizer=gala_wo_pc", f"fit_from={ckpt}",
                          *data_overrides(gr1), *fake, *small], tmp_path=reused)
    OmegaConf.update(cfg, "paths.output_dir", str(reused))
    again = tasks.main(cfg)
    assert again["fit_from"] == ckpt and again["global_step"] == 2
    for k in ("offline/denoised_action_mse", "offline/baseline_mean_action_mse", "offline/bridge_accuracy"):
        assert again[k] == trained[k], k
    policy = json.loads((reused / "sim" / "eval_config.json").read_text())["policy"]
    assert policy == recorded  # the same checkpoint (its digest), seed and sampling
    for override, differ in (("seed=43", "seed"), ("trainer.max_steps=3", "trainer")):
        other = compose_config(["experiment=app_c", "model/tokenizer=gala_wo_pc", f"fit_from={ckpt}",
                                *data_overrides(gr1), *fake, *small, override], tmp_path=tmp_path / differ)
        with pytest.raises(ValueError, match=rf"fit_from: .*recipe in \[.*'{differ}'"):
            stage2_sim.run(other)
    early = Path(ckpt).with_name("early.ckpt")  # the same run, a checkpoint before the recipe's last step
    torch.save({**torch.load(ckpt, map_location="cpu", weights_only=False), "global_step": 1}, early)
    OmegaConf.update(cfg, "fit_from", str(early))
    OmegaConf.update(cfg, "rerun", True)  # (its job dir holds the result above: not returned, computed)
    with pytest.raises(ValueError, match="saved at step 1, the recipe trains 2 steps"):
        stage2_sim.run(cfg)
    rows = aggregate(collect(sweep), ignore=["seed"], metrics=["success_rate_mean", "offline/denoised_action_mse"])
    assert [r.label for r in rows] == ["GALA", "GALA w/o PC"] and all(r.n_ok == 1 for r in rows)
    paths = write_table(rows, tmp_path / "table", title="app_c")
    assert "closed-loop success rate" in Path(paths["md"]).read_text()
    assert np.isfinite(rows[0].stats["offline/denoised_action_mse"][0])


def test_publishing_a_finished_run_checks_its_recipe(tmp_path):
    from gala_exp.tasks.publish import finished_run

    cfg = compose_config(["experiment=zoo_publish_vla"], tmp_path=tmp_path / "cmd")
    run = tmp_path / "run"
    (run / ".hydra").mkdir(parents=True)
    (run / "checkpoints").mkdir()
    ckpt = run / "checkpoints" / "last.ckpt"
    ckpt.write_bytes(b"x")
    record = {"status": "ok", "metrics": {"global_step": 2000}, "git_sha": "a" * 40}
    (run / "metrics.json").write_text(json.dumps(record))
    theirs = OmegaConf.merge(cfg, {"trainer": {"enable_progress_bar": False}})  # display only: the same recipe
    OmegaConf.save(theirs, run / ".hydra" / "config.yaml")
    metrics, path, sha = finished_run(str(ckpt), cfg)
    assert metrics["global_step"] == 2000 and path == str(ckpt) and sha == "a" * 40
    # how the head samples is not what it learned: a run without the recipe's inference setting is the same recipe
    sampled = OmegaConf.merge(theirs, {"model": {"action_head": {"inference_noise_scale": 0.0}}})
    OmegaConf.save(sampled, run / ".hydra" / "config.yaml")
    assert finished_run(str(ckpt), cfg)[1] == str(ckpt)
    OmegaConf.save(OmegaConf.merge(theirs, {"model": {"action_head": {"hidden_size": 8}}}),
                   run / ".hydra" / "config.yaml")
    with pytest.raises(ValueError, match=r"recipe in \['model'\]"):  # a trained setting of the head is not
        finished_run(str(ckpt), cfg)
    OmegaConf.save(OmegaConf.merge(theirs, {"model": {"optimizer": {"lr": 1.0}}, "seed": 7}),
                   run / ".hydra" / "config.yaml")
    with pytest.raises(ValueError, match=r"recipe in \['model', 'data', 'seed'\]"):  # data.seed follows the seed
        finished_run(str(ckpt), cfg)
    OmegaConf.save(theirs, run / ".hydra" / "config.yaml")
    (run / "metrics.json").write_text(json.dumps({**record, "git_sha": "a" * 40 + "-dirty"}))
    with pytest.raises(ValueError, match="not a clean commit"):
        finished_run(str(ckpt), cfg)


class _Recorded(torch.nn.Module):
    """A stand-in VLA for the offline evaluator: its predictions are a fixed function of the batch plus seeded
    noise, its bridge codes are constructed, and it saves both, so the metrics can be recomputed in numpy from what
    it saved. Its bridge head answers the code at even token positions and the next code at odd ones."""

    def __init__(self, metadata, spec):
        super().__init__()
        from types import SimpleNamespace

        self.model = SimpleNamespace(metadata=metadata, infer=self._infer, bridge_ce_predictors=self._bridge)
        self.spec, self.bridge_targets, self.device = spec, object(), torch.device("cpu")
        self.saved, self._codes, self._batches = [], None, 0

    def predict_action(self, *a, **kw):  # the evaluator only checks it exists
        raise AssertionError("the evaluator runs one infer() per batch")

    def attach_code_lookup(self, dm, *, cache=True):  # latent actions, no code cache: codes from each batch
        return None

    def backbone_inputs(self, b):
        return b

    def _infer(self, b, *, state, state_mask, embodiment_id, generator, num_steps):
        noise = torch.randn(b["action"].shape, generator=generator)
        pred = 0.5 * b["action"] + 0.3 * noise
        self.saved.append({k: (v.numpy().copy() if torch.is_tensor(v) else v) for k, v in {
            "pred": pred, "action": b["action"], "mask": b["action_mask"], "has_action": b["has_action"],
            "copy": b["copy_action"]}.items()})
        return pred, {"bridge_hidden": torch.zeros(pred.shape[0], self.spec.num_tokens, 1)}

    def code_targets(self, b):
        B, N = b["state"].shape[0], self.spec.num_tokens
        i = self._batches
        self._batches += 1
        sizes = torch.tensor([s.codebook_size for s in self.spec.streams for _ in range(s.num_tokens)])
        row = torch.arange(B)[:, None] + 4 * i
        codes = (row * 3 + torch.arange(N)[None] * 5) % 3 + (row % 2)  # codes 0..3, two positions' worth each
        codes = torch.minimum(codes, sizes - 1)
        codes[(row + torch.arange(N)[None]) % 7 == 0] = -1  # some absent
        self.saved[-1]["codes"] = codes.numpy().copy()
        return codes

    def _bridge(self, hidden, codes):
        valid = codes >= 0
        pos = torch.arange(codes.shape[1])[None].expand_as(codes)
        right = valid & (pos % 2 == 0)
        return {"accuracy": right.sum() / valid.sum().clamp(min=1), "count": valid.sum()}


def test_offline_metrics_recomputed_in_numpy_from_saved_predictions(trained, tmp_path, monkeypatch):
    """Independent of the model and of the evaluator's code: a stand-in saves its predictions and the batches'
    targets, masks and codes; numpy recomputes every metric. Two samples per batch have no actions (has_action
    false): they must count nowhere in the action metrics."""
    from gala_exp.data.datamodule import GalaDataModule
    from gala_exp.models.vla.bridge import BridgeSpec

    module, cfg = trained
    original = GalaDataModule.make_geometry

    def fewer_actions(self, batch, *, train):
        b = original(self, batch, train=train)
        b["has_action"] = b["has_action"].clone()
        b["has_action"][::2] = False
        return b

    monkeypatch.setattr(GalaDataModule, "make_geometry", fewer_actions)
    spec = BridgeSpec.from_list([{"name": "visual", "num_tokens": 4, "codebook_size": 16},
                                 {"name": "geometric", "num_tokens": 4, "codebook_size": 8}])
    stub = _Recorded(module.model.metadata, spec)
    out = VLAOfflineEvaluator(max_batches=3, figure_samples=0)(model=stub, cfg=cfg)
    saved = stub.saved
    assert len(saved) == 3 and all(not s["has_action"].all() and s["has_action"].any() for s in saved)
    m = np.concatenate([s["mask"] & s["has_action"][:, None, None] for s in saved])
    pred, act, copy = (np.concatenate([s[k] for s in saved]).astype(np.float64) for k in ("pred", "action", "copy"))
    n = m.sum()
    assert out["action_entries"] == n < np.concatenate([s["mask"] for s in saved]).sum()
    assert out["denoised_action_mse"] == pytest.approx(((pred - act) ** 2)[m].sum() / n, rel=1e-6)
    assert out["baseline_mean_action_mse"] == pytest.approx((act ** 2)[m].sum() / n, rel=1e-6)
    assert out["baseline_copy_state_mse"] == pytest.approx(((copy - act) ** 2)[m].sum() / n, rel=1e-6)
    # per key, in radians: de-normalised with the metadata's statistics (mean + z * std, keys in metadata order)
    stats = module.model.metadata["gr1_fourier"]["action"]
    off = 0
    for key, d in stats["keys"]:
        mean, std = np.asarray(stats["mean"][key]), np.asarray(stats["std"][key])
        std = np.where(std < 1e-6, 1.0, std)
        err = ((pred[..., off:off + d] - act[..., off:off + d]) * std) ** 2
        mk = m[..., off:off + d]
        assert out[f"action_rmse_rad/{key}"] == pytest.approx(np.sqrt(err[mk].mean()), rel=1e-5), key
        assert np.isfinite(mean).all()
        off += d
    # the bridge on constructed codes: right at even positions only; majority and chance from the code counts
    codes = np.concatenate([s["codes"] for s in saved])
    valid = codes >= 0
    pos = np.broadcast_to(np.arange(codes.shape[1]), codes.shape)
    assert out["bridge_accuracy"] == pytest.approx((valid & (pos % 2 == 0)).sum() / valid.sum(), rel=1e-6)
    sizes = np.array([16] * 4 + [8] * 4)
    majority = sum(np.bincount(codes[valid[:, j], j]).max() for j in range(8)) / valid.sum()
    chance = sum(valid[:, j].sum() / sizes[j] for j in range(8)) / valid.sum()
    assert out["bridge_majority_accuracy"] == pytest.approx(majority, rel=1e-9)
    assert out["bridge_chance_accuracy"] == pytest.approx(chance, rel=1e-9)
    assert 0 < out["bridge_accuracy"] < 1 and out["bridge_majority_accuracy"] < 1  # not a degenerate answer
