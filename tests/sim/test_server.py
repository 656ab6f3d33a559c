"""The GR00T-compatible policy server and client on loopback (an ephemeral port, never 5555): the wire format,
both GR00T envelopes, every bad-request case (each followed by a good request: the server keeps serving), client
timeouts, and a bounded load test."""

from __future__ import annotations

import io
import statistics
import threading
import time

import msgpack
import numpy as np
import pytest
import zmq

from gala_exp.contracts.gr00t import gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS as GR1_BODY_PARTS
from gala_exp.policies.base import ConstantPolicy, RandomPolicy
from gala_exp.policies.server import PolicyClient, PolicyServer, PolicyServerError, PolicyServerTimeout, packb, unpackb


class EchoPolicy:
    """Replies with the observation's state tiled over the chunk: each reply proves whose request it answers."""

    def get_modality_config(self):
        return gr1_modality_config()

    def reset(self, seed=None):
        pass

    def get_action(self, obs):
        return {f"action.{p}": np.tile(obs[f"state.{p}"].astype(np.float32), (16, 1)) for p in GR1_BODY_PARTS}


def obs(value: float = 0.0, hw: int = 32) -> dict:
    o = {f"state.{p}": np.full(d, value) for p, d in GR1_BODY_PARTS.items()}
    o["video.ego_view"] = np.zeros((hw, hw, 3), np.uint8)
    o["annotation.human.coarse_action"] = "pick the can"
    return o


@pytest.fixture
def server_factory():
    started = []

    def start(policy=None, **kw):
        server = PolicyServer(policy or EchoPolicy(), port=0, **kw)
        thread = threading.Thread(target=server.serve_forever, kwargs={"poll_ms": 20}, daemon=True)
        thread.start()
        started.append((server, thread))
        return server

    yield start
    for server, thread in started:
        server.stop()
        thread.join(5)


def test_wire_format_is_gr00t_np_save():
    a = np.arange(6, dtype=np.float32).reshape(2, 3)
    raw = msgpack.unpackb(packb({"x": a}), raw=False)
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    assert raw["x"] == {"__ndarray_class__": True, "as_npy": buf.getvalue()}  # GR00T's MsgSerializer form
    back = unpackb(packb({"x": a, "s": "text", "n": [1, 2]}))
    np.testing.assert_array_equal(back["x"], a)
    assert back["x"].dtype == np.float32 and back["s"] == "text" and back["n"] == [1, 2]
    # msgpack-numpy's form (GR00T's newest clients) decodes too; object arrays never do
    mnp = {b"nd": True, b"type": "<f4", b"kind": b"", b"shape": [2, 3], b"data": a.tobytes()}
    np.testing.assert_array_equal(unpackb(msgpack.packb({"x": mnp}))["x"], a)
    with pytest.raises(ValueError, match="object"):
        unpackb(msgpack.packb({"x": {**mnp, b"kind": b"O"}}))
    with pytest.raises(TypeError):
        packb({"x": np.array([object()])})


def test_endpoints_and_both_envelopes(server_factory):
    server = server_factory()
    with PolicyClient(port=server.port, timeout_ms=5000) as c:
        assert c.ping()
        mc = c.get_modality_config()
        assert mc["action"]["modality_keys"] == [f"action.{p}" for p in GR1_BODY_PARTS]
        assert mc["action"]["delta_indices"] == list(range(16))
        act = c.get_action(obs(0.5))
        assert set(act) == {f"action.{p}" for p in GR1_BODY_PARTS}
        assert act["action.waist"].shape == (16, 3) and np.all(act["action.waist"] == 0.5)
        c.reset(seed=3)
    with PolicyClient(port=server.port, timeout_ms=5000, gr00t_envelope="n1.5") as c:  # data = the observation
        assert c.get_action(obs(0.25))["action.left_arm"].shape == (16, 7)
        # GR00T's leading time axis (1, ...) and a batch (B, 1, ...) -> (B, 16, d)
        o = {k: (v[None] if isinstance(v, np.ndarray) else v) for k, v in obs(1.0).items()}
        assert c.get_action(o)["action.left_arm"].shape == (16, 7)
        b = {k: np.stack([v[None], v[None] * 2]) for k, v in obs(1.0).items() if isinstance(v, np.ndarray)}
        b["video.ego_view"] = b["video.ego_view"].astype(np.uint8)
        b["annotation.human.coarse_action"] = ["a", "b"]
        out = c.get_action(b)
        assert out["action.left_arm"].shape == (2, 16, 7)
        assert np.all(out["action.left_arm"][1] == 2.0)


def raw_request(port: int, payload: bytes) -> dict:
    ctx = zmq.Context.instance()
    s = ctx.socket(zmq.REQ)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.RCVTIMEO, 5000)
    s.connect(f"tcp://127.0.0.1:{port}")
    try:
        s.send(payload)
        return unpackb(s.recv())
    finally:
        s.close()


def test_bad_requests_get_errors_and_the_server_keeps_serving(server_factory):
    server = server_factory(api_token="s3cret", max_message_bytes=100_000)
    good = PolicyClient(port=server.port, timeout_ms=5000, api_token="s3cret")
    bad_token = PolicyClient(port=server.port, timeout_ms=5000, api_token="wrong")
    no_token = PolicyClient(port=server.port, timeout_ms=5000)
    missing = obs()
    del missing["state.waist"]
    wrong_shape = {**obs(), "state.left_arm": np.zeros(6)}
    wrong_dtype = {**obs(), "video.ego_view": np.zeros((32, 32, 3), np.float32)}
    int_state = {**obs(), "state.waist": np.zeros(3, np.int64)}
    cases = [
        (lambda: bad_token.ping(), "Unauthorized"),
        (lambda: no_token.get_modality_config(), "Unauthorized"),
        (lambda: good.call("teleport"), "unknown endpoint 'teleport'"),
        (lambda: good.get_action(missing), "missing observation key 'state.waist'"),
        (lambda: good.get_action(wrong_shape), r"state.left_arm: expected shape \(\.\.\., 7\)"),
        (lambda: good.get_action(wrong_dtype), "video.ego_view: expected a uint8 array"),
        (lambda: good.get_action(int_state), "state.waist: expected a float array"),
        (lambda: good.get_action(obs(hw=256)), "exceeds the server's limit of 100000 bytes"),
        (lambda: good.call("get_action", "not a dict"), "needs an observation dict"),
    ]
    for call, message in cases:
        with pytest.raises(PolicyServerError, match=message):
            call()
        assert good.ping()  # still serving
    assert "undecodable" in raw_request(server.port, b"\xc1 not msgpack")["error"]
    assert "a request is a dict" in raw_request(server.port, packb([1, 2]))["error"]
    assert good.get_action(obs(0.1))["action.left_arm"].shape == (16, 7)
    assert server.stats["errors"] == len(cases) + 2
    for c in (good, bad_token, no_token):
        c.close()


def test_dead_server_times_out_and_the_client_recovers(server_factory):
    probe = zmq.Context.instance().socket(zmq.REP)
    port = probe.bind_to_random_port("tcp://127.0.0.1")
    probe.close()  # a port nobody serves
    c = PolicyClient(port=port, timeout_ms=200)
    t0 = time.perf_counter()
    with pytest.raises(PolicyServerTimeout, match="no reply from the policy server"):
        c.get_modality_config()
    assert time.perf_counter() - t0 < 2.0
    assert not c.ping()  # the socket was reset: a second request is a timeout again, not a ZMQ state error
    server = PolicyServer(EchoPolicy(), port=port)  # the server comes up on that port: the same client now works
    th = threading.Thread(target=server.serve_forever, kwargs={"poll_ms": 20}, daemon=True)
    th.start()
    c.timeout_ms = 5000
    c._connect()
    assert c.ping()
    c.kill_server()
    th.join(5)
    assert not th.is_alive()
    c.close()


def test_load_1000_requests_from_4_clients_lose_none(server_factory, record_property):
    server = server_factory()
    per_client, errors, latencies = 250, [], []

    def run(k: int) -> None:
        with PolicyClient(port=server.port, timeout_ms=10000) as c:
            for i in range(per_client):
                v = k * 1000 + i
                t0 = time.perf_counter()
                a = c.get_action(obs(float(v)))
                latencies.append(time.perf_counter() - t0)
                if not np.all(a["action.right_hand"] == v):
                    errors.append((k, i))

    threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    wall = time.perf_counter() - t0
    assert not errors and len(latencies) == 4 * per_client
    assert server.stats == {"requests": 4 * per_client, "errors": 0}
    with PolicyClient(port=server.port) as c:  # single-client round trip on loopback, 32x32 frame
        single = []
        for _ in range(100):
            t1 = time.perf_counter()
            c.get_action(obs())
            single.append(time.perf_counter() - t1)
    record_property("load_requests_per_s", 4 * per_client / wall)
    record_property("roundtrip_median_ms", 1e3 * statistics.median(single))
    print(f"load: {4 * per_client} requests in {wall:.2f} s ({4 * per_client / wall:.0f}/s); single-client round "
          f"trip median {1e3 * statistics.median(single):.2f} ms")


def test_random_and_constant_policies():
    limits = {"left_arm": [-1, 1], "right_arm": [-1, 1], "left_hand": [0, 1.5], "right_hand": [0, 1.5],
              "waist": [[-1, -0.5, -0.7], [1, 1.2, 0.7]]}
    p = RandomPolicy(limits, seed=1)
    p.reset(seed=7)
    a = p.get_action(obs())
    p.reset(seed=7)
    b = p.get_action(obs())
    np.testing.assert_array_equal(a["action.waist"], b["action.waist"])  # same episode seed, same actions
    assert a["action.waist"].shape == (16, 3) and np.all(a["action.waist"][:, 1] >= -0.5)
    assert np.all((a["action.left_hand"] >= 0) & (a["action.left_hand"] <= 1.5))
    with pytest.raises(ValueError, match="no joint limits for 'waist'"):
        RandomPolicy({k: v for k, v in limits.items() if k != "waist"})
    c = ConstantPolicy({"waist": [0.1, 0.2, 0.3]})
    assert np.allclose(c.get_action(obs())["action.waist"], [0.1, 0.2, 0.3])
