"""The batch-first policy interface (gala_exp.policies.base.BasePolicy): one env's observation and GR00T's batched
form reach `_get_action` as the same B-first batch; actions are checked; the server answers a batch in one call."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from gala_exp.contracts.gr00t import ACTION_HORIZON, gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS
from gala_exp.policies.base import BasePolicy, RandomPolicy
from gala_exp.policies.server import PolicyClient, PolicyServer


class StateEcho(BasePolicy):
    """Each env's state tiled over the chunk; records the batches it was called with."""

    def __init__(self):
        self.calls = []

    def get_modality_config(self):
        return gr1_modality_config()

    def _get_action(self, batch, size):
        self.calls.append({k: (np.shape(v) if not isinstance(v, list) else len(v)) for k, v in batch.items()})
        return {f"action.{p}": np.repeat(np.asarray(batch[f"state.{p}"], np.float32)[:, None], ACTION_HORIZON, 1)
                for p in BODY_PARTS}


def obs(value: float, hw: int = 8) -> dict:
    o = {f"state.{p}": np.full(d, value) for p, d in BODY_PARTS.items()}
    o["video.ego_view"] = np.full((hw, hw, 3), int(value) % 255, np.uint8)
    o["annotation.human.coarse_action"] = f"task {value}"
    return o


def batched(*values: float) -> dict:
    singles = [obs(v) for v in values]
    out = {k: np.stack([s[k] for s in singles])[:, None] for k in singles[0] if k != "annotation.human.coarse_action"}
    out["annotation.human.coarse_action"] = [s["annotation.human.coarse_action"] for s in singles]
    return out


def test_one_env_and_a_batch_reach_the_policy_b_first():
    policy = StateEcho()
    one = policy.get_action(obs(2.0))
    assert {k: v.shape for k, v in one.items()} == {f"action.{p}": (16, d) for p, d in BODY_PARTS.items()}
    assert np.all(one["action.waist"] == 2.0)
    three = policy.get_action(batched(1.0, 2.0, 3.0))
    assert three["action.left_arm"].shape == (3, 16, 7)
    assert [float(three["action.waist"][i, 0, 0]) for i in range(3)] == [1.0, 2.0, 3.0]
    first, second = policy.calls
    assert first["video.ego_view"] == (1, 8, 8, 3) and first["state.left_arm"] == (1, 7)
    assert first["annotation.human.coarse_action"] == 1
    assert second["video.ego_view"] == (3, 8, 8, 3) and second["state.waist"] == (3, 3)
    assert second["annotation.human.coarse_action"] == 3


def test_actions_are_checked():
    class Bad(StateEcho):
        def __init__(self, fault):
            super().__init__()
            self.fault = fault

        def _get_action(self, batch, size):
            out = super()._get_action(batch, size)
            if self.fault == "shape":
                out["action.waist"] = out["action.waist"][:, :8]
            elif self.fault == "missing":
                del out["action.left_hand"]
            else:
                out["action.waist"][0, 0, 0] = np.nan
            return out

    with pytest.raises(ValueError, match=r"action.waist has shape \(1, 8, 3\), expected \(1, 16, 3\)"):
        Bad("shape").get_action(obs(0.0))
    with pytest.raises(ValueError, match="lacks"):
        Bad("missing").get_action(obs(0.0))
    with pytest.raises(FloatingPointError, match="action.waist"):
        Bad("nan").get_action(obs(0.0))


def test_a_batch_draws_what_single_queries_would():
    limits = {p: [-1.0, 1.0] for p in BODY_PARTS}
    a, b = RandomPolicy(limits, seed=3), RandomPolicy(limits, seed=3)
    a.reset(seed=7), b.reset(seed=7)
    together = a.get_action(batched(0.0, 1.0))
    apart = [b.get_action(obs(0.0)), b.get_action(obs(1.0))]
    assert all(np.array_equal(together[k], np.stack([x[k] for x in apart])) for k in together)


def test_the_server_answers_a_batch_with_one_call():
    policy = StateEcho()
    server = PolicyServer(policy, port=0)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_ms": 20}, daemon=True)
    thread.start()
    client = PolicyClient(port=server.port, timeout_ms=10000)
    try:
        out = client.get_action(batched(4.0, 5.0, 6.0, 7.0))
        assert out["action.right_hand"].shape == (4, 16, 6)
        assert [float(out["action.waist"][i, 0, 0]) for i in range(4)] == [4.0, 5.0, 6.0, 7.0]
        assert len(policy.calls) == 1 and policy.calls[0]["state.waist"] == (4, 3)
    finally:
        client.close()
        server.stop()
        thread.join(5)
