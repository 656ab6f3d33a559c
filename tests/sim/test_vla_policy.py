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
from gala_testing import compose_config  # noqa: E402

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
