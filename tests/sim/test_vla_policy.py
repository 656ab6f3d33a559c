"""The stage-2 VLA as a simulator policy (gala_exp.policies.vla): GR00T observation dicts in, de-normalised
absolute chunks out with the checkpoint's statistics; seeded per episode; batched = one by one; served over the
policy server; bad input is a clear error."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers")

from gala_exp.processors.stage2 import ActionNormalizer  # noqa: E402
from gala_exp.contracts.gr00t import ObservationError  # noqa: E402
from gala_exp.policies.vla import VLAPolicy  # noqa: E402
from gala_testing import StandInHead, compose_config  # noqa: E402

KEYS = [("right_arm", 7), ("right_hand", 6), ("left_arm", 7), ("left_hand", 6), ("waist", 3)]


@pytest.fixture(scope="module")
def module(tmp_path_factory):
    import hydra

    cfg = compose_config(["model=vla"], tmp_path=tmp_path_factory.mktemp("vla"))
    torch.manual_seed(0)
    m = hydra.utils.instantiate(cfg.model).eval()
    g = np.random.default_rng(0)
    norm = ActionNormalizer.fit(g.normal(size=(200, 29)) * 0.3 + 0.5, None, KEYS)
    m.model.metadata = {"gr1_fourier": {"embodiment_id": 24, "action": norm.to_dict(),
                                        "state_keys": [list(k) for k in KEYS]}}
    return m


def _fit_data() -> np.ndarray:
    """The actions the fixture's normaliser was fitted on (the same draw)."""
    return np.random.default_rng(0).normal(size=(200, 29)) * 0.3 + 0.5


def obs(seed=0, size=128):
    g = np.random.default_rng(seed)
    o = {f"state.{k}": g.normal(size=d) * 0.2 for k, d in KEYS}
    o["video.ego_view"] = g.integers(0, 256, (size, size, 3), dtype=np.uint8)
    o["annotation.human.coarse_action"] = "unlocked_waist: pick the can from the plate and place it in the bin"
    return o


def test_chunks_are_denormalised_seeded_and_batched_like_single_queries(module):
    policy = VLAPolicy(module)
    policy.reset(seed=3)
    a = policy.get_action(obs(0))
    assert set(a) == {f"action.{k}" for k, _ in KEYS}
    assert all(a[f"action.{k}"].shape == (16, d) and a[f"action.{k}"].dtype == np.float32 for k, d in KEYS)
    policy.reset(seed=3)
    again = policy.get_action(obs(0))
    assert all(np.array_equal(v, again[k]) for k, v in a.items())  # the same episode seed, the same chunk
    assert not np.array_equal(policy.get_action(obs(0))["action.waist"], a["action.waist"])  # fresh noise
    policy.reset(seed=4)
    assert not np.array_equal(policy.get_action(obs(0))["action.waist"], a["action.waist"])
    # de-normalisation: with the model's output replaced by zeros, the chunk is the training mean per key
    zero = VLAPolicy(module)
    zero.module = type("Z", (), {"predict_action": lambda self, b, **kw: torch.zeros(len(b["language"]), 16, 128),
                                 "eval": lambda self: self})()
    z = zero.get_action(obs(1))
    assert np.allclose(z["action.waist"], zero.normalizer.mean["waist"], atol=1e-6)
    # a batched request (B, 1, ...) answers (B, 16, d), each row the single query's under the same noise draws
    batched = {k: (np.stack([obs(0)[k], obs(1)[k]])[:, None] if not isinstance(obs(0)[k], str)
                   else [obs(0)[k], obs(1)[k]]) for k in obs(0)}
    zb = zero.get_action(batched)
    assert zb["action.left_arm"].shape == (2, 16, 7)
    assert np.allclose(zb["action.left_arm"][1], z["action.left_arm"])


def test_bad_observations_and_metadata_are_clear_errors(module):
    policy = VLAPolicy(module)
    bad = obs()
    del bad["state.waist"]
    with pytest.raises(ObservationError, match="state.waist"):
        policy.get_action(bad)
    bad = obs()
    bad["video.ego_view"] = bad["video.ego_view"].astype(np.float32)
    with pytest.raises(ObservationError, match="video.ego_view"):
        policy.get_action(bad)
    with pytest.raises(ValueError, match="no statistics for 'xhand'"):
        VLAPolicy(module, embodiment="xhand")
    headless = type("H", (), {"eval": lambda self: self,
                              "model": type("M", (), {"metadata": module.model.metadata})()})()
    with pytest.raises(ValueError, match="no action_head"):
        VLAPolicy(headless)


def test_noise_scale_scales_the_keyed_draws_and_zero_is_deterministic(module):
    class Spy:  # records the initial noise each query integrates from; answers zeros
        def __init__(self, inner):
            self.model, self.seen = inner.model, []

        def eval(self):
            return self

        def predict_action(self, batch, noise=None, num_steps=None):
            self.seen.append((noise.clone(), num_steps))
            return torch.zeros(len(batch["language"]), 16, 128)

    draws = {}
    for scale in (1.0, 0.5, 0.0):
        policy = VLAPolicy(Spy(module), noise_scale=scale, num_steps=7)
        policy.reset(seed=5)
        policy.get_action(obs(0))
        policy.get_action(obs(0))
        draws[scale] = [n for n, _ in policy.module.seen]
        assert all(k == 7 for _, k in policy.module.seen)
    assert not torch.equal(draws[1.0][0], draws[1.0][1])  # each query its own keyed draw
    for a, b in zip(draws[1.0], draws[0.5]):
        assert torch.allclose(b, 0.5 * a)  # the same directions, half the radius
    assert all(not n.any() for n in draws[0.0])
    # the real model: from x_0 = 0 the chunk is one function of the observation, whatever the episode seed
    zero = VLAPolicy(module, noise_scale=0.0)
    zero.reset(seed=1)
    a = zero.get_action(obs(0))
    zero.reset(seed=2)
    b = zero.get_action(obs(0))
    assert all(np.array_equal(v, b[k]) for k, v in a.items())
    one = VLAPolicy(module)
    one.reset(seed=1)
    assert not np.allclose(one.get_action(obs(0))["action.right_arm"], a["action.right_arm"])
    for bad in (-0.1, float("nan")):
        with pytest.raises(ValueError, match="noise_scale"):
            VLAPolicy(module, noise_scale=bad)
    with pytest.raises(ValueError, match="num_steps"):
        VLAPolicy(module, num_steps=0)
    assert VLAPolicy(module, noise_scale=0.25).describe()["noise_scale"] == 0.25
    # None: the scale the model's config carries (action_head.inference_noise_scale), here and in the head's own draw
    head = module.model.action_head
    assert VLAPolicy(module).noise_scale == 1.0
    head.inference_noise_scale = 0.0
    try:
        own = VLAPolicy(module)
        own.reset(seed=9)
        assert own.noise_scale == 0.0 and all(np.array_equal(v, own.get_action(obs(0))[k]) for k, v in a.items())
        ctx, state = torch.randn(2, 5, 128), torch.randn(2, 128)
        slot = torch.full((2,), 24, dtype=torch.long)
        drawn = head.get_action(ctx, state, slot, generator=torch.Generator().manual_seed(0))
        torch.testing.assert_close(drawn, head.get_action(ctx, state, slot, noise=torch.zeros(2, 16, 128)))
    finally:
        head.inference_noise_scale = 1.0
    import gala_exp.models.vla.action_head as ah

    with pytest.raises(ValueError, match="inference_noise_scale"):
        ah.FlowMatchingActionHead(backbone_embedding_dim=128, hidden_size=64, input_embedding_dim=64, num_layers=1,
                                  num_heads=4, head_dim=16, vl_layers=0, inference_noise_scale=-1.0)


def test_served_over_the_policy_server(module):
    import threading

    from gala_exp.policies.server import PolicyClient, PolicyServer

    server = PolicyServer(VLAPolicy(module), port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    client = PolicyClient(port=server.port, timeout_ms=20000)
    try:
        client.reset(seed=3)
        a = client.get_action(obs(0))
        local = VLAPolicy(module)
        local.reset(seed=3)
        assert np.allclose(a["action.right_hand"], local.get_action(obs(0))["action.right_hand"], atol=1e-6)
    finally:
        client.kill_server()
        client.close()
        thread.join(20)


def test_a_privileged_policy_reads_the_environment_state(module):
    """A model trained with the privileged control (state keys + ``environment``) asks for ``state.environment``
    and hands it to the model after the joints, sin/cos-encoded like every key."""
    import copy

    from gala_exp.processors.stage2 import encode_state

    seen = {}

    class Spy:
        model = type("M", (), {"action_head": StandInHead()})()

        def eval(self):
            return self

        def predict_action(self, batch, **kw):
            seen.update(batch)
            return torch.zeros(len(batch["language"]), 16, 128)

    meta = copy.deepcopy(module.model.metadata)
    meta["gr1_fourier"]["state_keys"] = [list(k) for k in KEYS] + [["environment", 6]]
    spy = Spy()
    spy.model.metadata = meta
    policy = VLAPolicy(spy)
    o = obs(2)
    with pytest.raises(ObservationError, match="state.environment"):
        policy.get_action(o)
    o["state.environment"] = np.array([-0.2, -0.25, 0.9, -0.17, 0.05, 0.88])
    policy.get_action(o)
    raw = np.concatenate([o[f"state.{k}"] for k, _ in KEYS] + [o["state.environment"]])
    want, _ = encode_state(torch.from_numpy(raw)[None], None, KEYS + [("environment", 6)])
    assert torch.equal(seen["state"], want)


def test_the_policy_crops_and_resizes_as_the_training_data_did(module):
    """The frame transform's settings ride in the metadata (the datamodule writes them): a model trained at 112
    is handed 112 x 112 frames, the eval crop of the training transform; older metadata without them means 224."""
    import copy

    from gala_exp.processors.stage2 import GR1VideoTransform

    seen = {}

    class Spy:
        model = type("M", (), {"action_head": StandInHead()})()

        def eval(self):
            return self

        def predict_action(self, batch, **kw):
            seen.update(batch)
            return torch.zeros(len(batch["language"]), 16, 128)

    o = obs(3)
    for video, side in (({"size": 112, "crop_scale": 0.9}, 112), (None, 224)):
        meta = copy.deepcopy(module.model.metadata)
        if video is not None:
            meta["gr1_fourier"]["video"] = GR1VideoTransform(**video).to_dict()
        spy = Spy()
        spy.model.metadata = meta
        VLAPolicy(spy).get_action(o)
        assert seen["image"].shape == (1, side, side, 3)
        ref = GR1VideoTransform(**(video or {}))(torch.from_numpy(o["video.ego_view"]).permute(2, 0, 1)[None],
                                                 train=False)
        want = (ref * 255).round().clamp(0, 255).to(torch.uint8).permute(0, 2, 3, 1)
        assert torch.equal(seen["image"], want)


def test_a_relative_model_adds_the_current_joints(module):
    """A model trained on relative chunks (metadata relative_actions): its de-normalised offsets plus the observed
    joints of each part are the commanded targets; with a zero output that is mean offset + state."""
    import copy

    meta = copy.deepcopy(module.model.metadata)
    meta["gr1_fourier"]["relative_actions"] = True
    model = type("M", (), {"metadata": meta, "action_head": StandInHead()})()
    zero = type("Z", (), {"predict_action": lambda self, b, **kw: torch.zeros(len(b["language"]), 16, 128),
                          "eval": lambda self: self, "model": model})()
    policy = VLAPolicy(zero)
    o = obs(4)
    a = policy.get_action(o)
    for k, d in KEYS:
        want = o[f"state.{k}"][None, :] + policy.normalizer.mean[k][None, :]
        np.testing.assert_allclose(a[f"action.{k}"], np.broadcast_to(want, (16, d)), atol=1e-5)


def test_every_key_is_denormalised_with_its_own_columns_statistics(module):
    """Against numpy: a model output whose every column holds a different value, de-normalised, equals
    output * std + mean of that column of the fitting data (population std), key by key in the metadata's order;
    swapping two keys' statistics (e.g. left and right arm) would fail."""
    data = _fit_data()
    mean, std = data.mean(0), data.std(0)
    out = torch.zeros(2, 16, 128)
    out[:, :, :29] = (torch.arange(29, dtype=torch.float32) * 0.1 - 1.4)[None, None] \
        + torch.arange(16, dtype=torch.float32)[None, :, None] * 0.01 + torch.tensor([0.0, 0.5])[:, None, None]
    policy = VLAPolicy(module)
    policy.module = type("Fixed", (), {"predict_action": lambda self, b, **kw: out[: len(b["language"])],
                                       "eval": lambda self: self})()
    batched = {k: (np.stack([obs(0)[k], obs(1)[k]])[:, None] if not isinstance(obs(0)[k], str)
                   else [obs(0)[k], obs(1)[k]]) for k in obs(0)}
    got = policy.get_action(batched)
    assert set(got) == {f"action.{k}" for k, _ in KEYS}
    off = 0
    for k, d in KEYS:
        want = out[:, :, off:off + d].double().numpy() * std[off:off + d] + mean[off:off + d]
        assert got[f"action.{k}"].shape == (2, 16, d)
        assert np.allclose(got[f"action.{k}"], want, atol=1e-5), k
        off += d
    # the check can fail: the left arm's columns de-normalised with the right arm's statistics differ
    right = out[:, :, 13:20].double().numpy() * std[0:7] + mean[0:7]
    assert not np.allclose(got["action.left_arm"], right, atol=1e-3)
