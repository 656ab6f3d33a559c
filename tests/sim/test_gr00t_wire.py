"""Conformance of the policy wire with every GR00T generation, both directions, on loopback (ephemeral ports).

The GR00T sides are written here from the documented formats (gr00t/eval/service.py in N1.5,
gr00t/policy/server_client.py in N1.6 and main; FIELD_NOTES): their encoders and decoders, with msgpack-numpy where
GR00T uses it, and ModalityConfig classes as strict as theirs (main's is a dataclass: an unknown field is a
TypeError). Our server must answer their clients in their encoding, and our client must work against servers that
behave as theirs; malformed traffic never stops our server.
"""

from __future__ import annotations

import dataclasses
import io
import json
import threading

import msgpack
import msgpack_numpy
import numpy as np
import pytest
import zmq

from gala_exp.contracts.gr00t import gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS
from gala_exp.policies.server import PolicyClient, PolicyServer, PolicyServerError

RAW_CAMERA = "video.ego_view_bg_crop_pad_res256_freq20"


@dataclasses.dataclass
class MainModalityConfig:
    """As strict as GR00T main's dataclass: only its fields."""

    delta_indices: list
    modality_keys: list
    sin_cos_embedding_keys: list | None = None
    mean_std_embedding_keys: list | None = None
    action_configs: list | None = None


class N15ModalityConfig:
    """N1.5's pydantic model reads a JSON string; it needs both fields."""

    def __init__(self, delta_indices, modality_keys, **_ignored):
        self.delta_indices, self.modality_keys = delta_indices, modality_keys


# ------------------------------------------------------------------------------------- GR00T's codecs, per the docs
def n15_packb(obj):
    def enc(o):
        if isinstance(o, np.ndarray):
            buf = io.BytesIO()
            np.save(buf, o, allow_pickle=False)
            return {"__ndarray_class__": True, "as_npy": buf.getvalue()}
        return o
    return msgpack.packb(obj, default=enc)


def n15_unpackb(data):
    def dec(o):
        if "__ModalityConfig_class__" in o:
            o = N15ModalityConfig(**json.loads(o["as_json"]))
        elif "__ndarray_class__" in o:
            o = np.load(io.BytesIO(o["as_npy"]), allow_pickle=False)
        return o
    return msgpack.unpackb(data, object_hook=dec)


def main_packb(obj):
    return msgpack_numpy.packb(obj, default=msgpack_numpy.encode)


def main_unpackb(data):
    def dec(o):
        if not isinstance(o, dict):
            return o
        if "__ModalityConfig__" in o or b"__ModalityConfig__" in o:
            return MainModalityConfig(**o["as_json"])
        return msgpack_numpy.decode(o)
    return msgpack_numpy.unpackb(data, object_hook=dec, raw=False)


class Echo:
    """Each chunk carries its request's state: a reply proves whose request it answers."""

    def __init__(self):
        self.batches = []

    def get_modality_config(self):
        return gr1_modality_config()

    def reset(self, seed=None):
        pass

    def get_action(self, obs):
        self.batches.append(None)
        return {f"action.{p}": np.tile(np.asarray(obs[f"state.{p}"], np.float64), (16, 1)) for p in BODY_PARTS}


def one_env(value=0.5, hw=16, camera="video.ego_view"):
    o = {f"state.{p}": np.full(d, value) for p, d in BODY_PARTS.items()}
    o[camera] = np.zeros((hw, hw, 3), np.uint8)
    o["annotation.human.coarse_action"] = "pick the can"
    return o


def batched(values, hw=16, camera="video.ego_view"):
    """What GR00T main's sim wrapper sends: flat keys, (B, T, ...) arrays, float32 states, B strings."""
    b = len(values)
    o = {f"state.{p}": np.stack([np.full((1, d), v, np.float32) for v in values]) for p, d in BODY_PARTS.items()}
    o[camera] = np.zeros((b, 1, hw, hw, 3), np.uint8)
    o["annotation.human.coarse_action"] = ["pick the can"] * b
    return o


@pytest.fixture
def server():
    srv = PolicyServer(Echo(), port=0)
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_ms": 20}, daemon=True)
    thread.start()
    yield srv
    srv.stop()
    thread.join(5)


def request(port, payload, frames=None, timeout_ms=5000):
    """One raw REQ exchange (as GR00T's clients do it); ``frames`` sends a multipart message instead."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVTIMEO, timeout_ms)
    sock.connect(f"tcp://127.0.0.1:{port}")
    try:
        if frames is not None:
            sock.send_multipart(frames)
        else:
            sock.send(payload)
        return sock.recv()
    finally:
        sock.close(linger=0)
        ctx.term()


# ------------------------------------------------------------------------------------- GR00T clients -> our server
def test_a_gr00t_n15_client_gets_np_save_arrays_and_n15_modality_configs(server):
    reply = n15_unpackb(request(server.port, n15_packb({"endpoint": "get_action", "data": one_env(0.25)})))
    assert set(reply) == {f"action.{p}" for p in BODY_PARTS}
    for p, d in BODY_PARTS.items():
        a = reply[f"action.{p}"]
        assert isinstance(a, np.ndarray) and a.shape == (16, d) and a.dtype == np.float32
        assert np.all(a == 0.25)
    cfg = n15_unpackb(request(server.port, n15_packb({"endpoint": "get_modality_config"})))
    assert isinstance(cfg["video"], N15ModalityConfig) and cfg["video"].modality_keys == ["video.ego_view"]
    assert cfg["action"].delta_indices == list(range(16))


def test_a_gr00t_main_client_gets_msgpack_numpy_batches_and_main_modality_configs(server):
    req = {"endpoint": "get_action", "data": {"observation": batched([0.1, 0.2, 0.3]), "options": None}}
    action, info = main_unpackb(request(server.port, main_packb(req)))
    assert info == {}
    for p, d in BODY_PARTS.items():
        a = action[f"action.{p}"]
        assert isinstance(a, np.ndarray) and a.shape == (3, 16, d) and a.dtype == np.float32
        np.testing.assert_allclose(a[:, 0, 0], [0.1, 0.2, 0.3], rtol=1e-6)
    # the modality config request carries no arrays: answered in the encoding the last request showed
    cfg = main_unpackb(request(server.port, main_packb({"endpoint": "get_modality_config"})))
    assert isinstance(cfg["state"], MainModalityConfig)  # a field main's dataclass lacks would be a TypeError
    assert cfg["state"].modality_keys == [f"state.{p}" for p in BODY_PARTS]
    reset = main_unpackb(request(server.port, main_packb({"endpoint": "reset", "data": {"options": None}})))
    assert reset == {}


def test_the_raw_robocasa_camera_key_and_nested_observations_are_served(server):
    raw = {"endpoint": "get_action", "data": {"observation": batched([0.7], camera=RAW_CAMERA), "options": None}}
    action, _ = main_unpackb(request(server.port, main_packb(raw)))
    assert action["action.waist"].shape == (1, 16, 3) and np.allclose(action["action.waist"], 0.7)
    flat = batched([0.4, 0.6])
    nested = {"video": {"ego_view": flat.pop("video.ego_view")},
              "state": {k.split(".", 1)[1]: flat.pop(k) for k in list(flat) if k.startswith("state.")},
              "language": {"annotation.human.coarse_action": [[s] for s in flat["annotation.human.coarse_action"]]}}
    action, _ = main_unpackb(request(server.port, main_packb({"endpoint": "get_action",
                                                               "data": {"observation": nested, "options": None}})))
    np.testing.assert_allclose(action["action.left_arm"][:, 0, 0], [0.4, 0.6], rtol=1e-6)


def test_malformed_traffic_gets_an_error_reply_and_the_server_keeps_serving(server):
    ping = n15_packb({"endpoint": "ping"})
    # a two-frame message used to kill the serving thread (REP's send after a partial recv)
    err = n15_unpackb(request(server.port, None, frames=[ping, b"second frame"]))
    assert "multipart" in err["error"]
    for bad in (b"\xc1 not msgpack", msgpack.packb([1, 2, 3]), msgpack.packb({"endpoint": 7}),
                msgpack.packb({"endpoint": "get_action", "data": "a string"}),
                main_packb({"endpoint": "get_action", "data": {"observation": {"video.ego_view": 3}}}),
                # one message mixing both encodings
                msgpack.packb({"endpoint": "get_action", "data": {
                    "a": msgpack_numpy.encode(np.zeros(2)),
                    "b": {"__ndarray_class__": True, "as_npy": n15_packb(np.zeros(2))}}})):
        assert "error" in n15_unpackb(request(server.port, bad)) or "error" in main_unpackb(request(server.port, bad))
    obj = {b"nd": True, b"type": "|O", b"kind": b"", b"shape": [1], b"data": b"\x00" * 8}
    assert "object arrays" in main_unpackb(request(server.port, msgpack.packb({"endpoint": "ping", "x": obj})))[
        "error"]
    pong = n15_unpackb(request(server.port, ping))
    assert pong["status"] == "ok" and pong["policy"]["class"].endswith("Echo")  # and what it serves


# ------------------------------------------------------------------------------------- our client -> GR00T servers
class GrootLikeServer:
    """A REP server that behaves as GR00T's of one generation: its codec, its envelope, its reply; it records
    what it was sent and asserts the shapes its policy wrapper would."""

    def __init__(self, generation):
        self.generation, self.seen = generation, []
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.REP)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.port = self.sock.bind_to_random_port("tcp://127.0.0.1")
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self):
        unpack, pack = (n15_unpackb, n15_packb) if self.generation == "n1.5" else (main_unpackb, main_packb)
        while True:
            try:
                if not self.sock.poll(2000):
                    return
                req = unpack(self.sock.recv())
            except zmq.ZMQError:
                return
            self.seen.append(req)
            endpoint, data = req.get("endpoint"), req.get("data")
            if endpoint == "kill":
                self.sock.send(pack({}))
                return
            if endpoint != "get_action":
                self.sock.send(pack({"status": "ok"}))
                continue
            if self.generation == "n1.5":
                obs = data
                act = {f"action.{p}": np.full((16, d), float(obs[f"state.{p}"][0])) for p, d in BODY_PARTS.items()}
                self.sock.send(pack(act))
            else:
                obs = data["observation"]
                b = len(obs["annotation.human.coarse_action"])
                act = {f"action.{p}": np.repeat(obs[f"state.{p}"][:, :1, :1], 16, 1).repeat(d, 2).astype(np.float32)
                       for p, d in BODY_PARTS.items()}
                assert all(v.shape[0] == b for v in act.values())
                self.sock.send(pack([act, {}]))

    def close(self):
        self.thread.join(5)
        self.sock.close(linger=0)
        self.ctx.term()


@pytest.mark.parametrize("envelope", ["n1.6", "main"])
def test_our_client_speaks_n16_and_main_to_a_gr00t_server(envelope):
    srv = GrootLikeServer("main")
    try:
        with PolicyClient(port=srv.port, timeout_ms=5000, gr00t_envelope=envelope) as c:
            action = c.get_action(one_env(0.3))
            c.kill_server()
        obs = srv.seen[0]["data"]["observation"]
        assert srv.seen[0]["data"]["options"] is None
        assert obs["video.ego_view"].shape == (1, 1, 16, 16, 3) and obs["video.ego_view"].dtype == np.uint8
        assert obs["state.left_arm"].shape == (1, 1, 7) and obs["state.left_arm"].dtype == np.float32
        assert obs["annotation.human.coarse_action"] == ["pick the can"]  # a list of B strings, not a bare str
        for p, d in BODY_PARTS.items():
            assert action[f"action.{p}"].shape == (16, d)
            np.testing.assert_allclose(action[f"action.{p}"], 0.3, rtol=1e-6)
    finally:
        srv.close()


def test_our_client_speaks_n15_to_a_gr00t_n15_server():
    srv = GrootLikeServer("n1.5")
    try:
        with PolicyClient(port=srv.port, timeout_ms=5000, gr00t_envelope="n1.5") as c:
            action = c.get_action(one_env(0.6))
            c.kill_server()
        assert srv.seen[0]["data"]["state.waist"].shape == (3,)  # the bare, unbatched observation
        assert action["action.waist"].shape == (16, 3) and np.allclose(action["action.waist"], 0.6)
    finally:
        srv.close()


def test_a_reply_for_more_envs_than_asked_is_an_error():
    from gala_exp.policies.server import strip_batch_axis

    with pytest.raises(PolicyServerError, match="batch 1"):
        strip_batch_axis({"action.waist": np.zeros((2, 16, 3))})
    assert strip_batch_axis({"action.waist": np.zeros((1, 16, 3))})["action.waist"].shape == (16, 3)


# ------------------------------------------------------------------------------------- reproducible served evaluations
def _records(out):
    rows = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    return sorted((r["task"], r["episode"], r["seed"], r["success"], r["success_step"], r["steps"]) for r in rows)


def test_a_served_evaluation_with_two_workers_draws_exactly_what_an_in_process_one_does(tmp_path):
    """Episodes of two workers interleave on one server-side policy; the queries' identities sent by our client
    key its draws, so every episode's outcome (here the step at which a random draw passes the gate) is the one
    the in-process evaluation gets."""
    from fake_envs import FakeEnvFactory

    from gala_exp.eval.rollout import evaluate
    from gala_exp.policies.base import RandomPolicy

    limits = {p: [-1.0, 1.0] for p in BODY_PARTS}
    kw = dict(tasks=["pnp_a", "pnp_b"], episodes=4, max_steps=96, action_steps=8, seed=3,
              env_factory=FakeEnvFactory(gate=0.95), videos_per_task=0, progress=False)
    evaluate(RandomPolicy(limits, seed=5), out_dir=tmp_path / "local", workers=0, **kw)
    local = _records(tmp_path / "local")
    steps = [r[4] for r in local]
    assert len(set(steps)) > 3, steps  # the outcome does follow the draws: episodes differ
    srv = PolicyServer(RandomPolicy(limits, seed=5), port=0)
    thread = threading.Thread(target=srv.serve_forever, kwargs={"poll_ms": 10}, daemon=True)
    thread.start()
    try:
        with PolicyClient(port=srv.port, timeout_ms=20000) as client:
            evaluate(client, out_dir=tmp_path / "served", workers=2, **kw)
    finally:
        srv.stop()
        thread.join(5)
    assert _records(tmp_path / "served") == local
    assert srv.stats["errors"] == 0


class FailsAfter(Echo):
    """Answers ``n`` queries, then raises: a server whose policy breaks mid-evaluation."""

    def __init__(self, n):
        super().__init__()
        self.n = n

    def get_action(self, obs):
        if len(self.batches) >= self.n:
            raise RuntimeError("CUDA out of memory (a stand-in)")
        return super().get_action(obs)


@pytest.mark.parametrize("workers", [0, 2])
def test_a_server_error_aborts_the_evaluation_loudly_and_a_rerun_resumes(tmp_path, workers):
    """Never a 0% table: the error names the episode and the server's message; no table is written; the episodes
    done so far stay, and a rerun against a working server completes them."""
    from fake_envs import FakeEnvFactory

    from gala_exp.eval.rollout import EvaluationAborted, evaluate

    kw = dict(tasks=["pnp_a", "pnp_b"], episodes=3, max_steps=32, env_factory=FakeEnvFactory(success_step=20),
              out_dir=tmp_path / "ev", videos_per_task=0, progress=False, workers=workers)

    def serve(policy):
        srv = PolicyServer(policy, port=0)
        th = threading.Thread(target=srv.serve_forever, kwargs={"poll_ms": 10}, daemon=True)
        th.start()
        return srv, th

    srv, th = serve(FailsAfter(5))  # 2 queries per episode: the third episode's second query fails
    try:
        with PolicyClient(port=srv.port, timeout_ms=10000) as client, pytest.raises(
                EvaluationAborted, match=r"aborted at .* episode .*CUDA out of memory.*rerun"):
            evaluate(client, **kw)
    finally:
        srv.stop()
        th.join(5)
    out = tmp_path / "ev"
    assert not (out / "per_task.md").exists()  # no table of a broken run
    done = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert 1 <= len(done) <= 4 and all(r["error"] is None and r["success"] for r in done)
    srv, th = serve(Echo())
    try:
        with PolicyClient(port=srv.port, timeout_ms=10000) as client:
            metrics = evaluate(client, **kw)
    finally:
        srv.stop()
        th.join(5)
    assert metrics["episodes"] == 6 and metrics["success_rate_mean"] == 1.0 and metrics["errors"] == 0


class FakeRoboCasaVectorEnv:
    """B fake GR-1 envs behind one (B, T) interface, as GR00T N1.6's rollout client sees RoboCasa's vector env:
    observations batched (B, T=1, ...) under RoboCasa's raw camera key with B instructions; ``step`` takes one
    action per env, ``(B, d)`` per key."""

    def __init__(self, n, success_steps):
        from fake_envs import FakeGR1Env

        self.envs = [FakeGR1Env(f"env{i}", success_step=k, robocasa_keys=True) for i, k in enumerate(success_steps)]
        self.n = n

    def _batch(self, obs):
        out = {}
        for k in obs[0]:
            v = [o[k] for o in obs]
            out[k] = list(v) if isinstance(v[0], str) else np.stack(v)[:, None].astype(
                np.float32 if np.asarray(v[0]).dtype.kind == "f" else np.asarray(v[0]).dtype)
        return out

    def reset(self, seed=0):
        return self._batch([e.reset(seed=seed + i)[0] for i, e in enumerate(self.envs)])

    def step(self, action):
        res = [e.step({k: v[i] for k, v in action.items()}) for i, e in enumerate(self.envs)]
        return self._batch([r[0] for r in res]), np.array([r[4]["success"] for r in res])


def test_a_gr00t_style_rollout_over_a_vector_env_is_served_in_batches(server):
    """GR00T N1.6's rollout loop against our server: B = 2 envs per request, the reply's (B, 16, d) chunk stepped
    into the vector env; successes come where the envs put them. (This policy is not a BasePolicy, so the server
    asks it env by env; a BasePolicy answers a batch in one call: test_policy_interface.)"""
    venv = FakeRoboCasaVectorEnv(2, success_steps=[5, 21])
    obs, success = venv.reset(), np.zeros(2, bool)
    calls_before = len(server.policy.batches)
    for _chunk in range(2):
        req = {"endpoint": "get_action", "data": {"observation": obs, "options": None}}
        action, _ = main_unpackb(request(server.port, main_packb(req)))
        assert all(v.shape[:2] == (2, 16) for v in action.values())
        for t in range(16):
            obs, ok = venv.step({k: v[:, t] for k, v in action.items()})
            success |= ok
    assert success.tolist() == [True, True]
    assert server.stats["errors"] == 0 and len(server.policy.batches) - calls_before == 2 * 2
