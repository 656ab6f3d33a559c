"""A GR00T-compatible policy server and its client: ZMQ REQ/REP over TCP, msgpack, ndarrays as ``np.save`` bytes.

Light on purpose (numpy, pyzmq, msgpack and the stdlib): the client half runs inside RoboCasa's own environment
(:mod:`gala_exp.eval.robocasa`), and the server runs any :class:`~gala_exp.policies.base.Policy`.

Wire format (GR00T's ``gr00t/policy/server_client.py``, the N1.5 - N1.6 releases)::

    request  = msgpack({"endpoint": "get_action", "data": {...}, "api_token": "..."?})
    ndarray  = {"__ndarray_class__": True, "as_npy": <np.save(..., allow_pickle=False) bytes>}
    reply    = msgpack(result)  or  msgpack({"error": "<what went wrong>"})

Endpoints: ``ping`` -> ``{"status": "ok", ...}``; ``get_modality_config`` -> the policy's modality config;
``get_action`` -> the action chunk; ``reset``; ``kill`` -> replies, then the server stops. ``get_action`` takes
both GR00T envelopes: N1.6's ``data = {"observation": obs, "options": ...}`` (answered ``[action, info]``) and
N1.5's ``data = obs`` (answered ``action``). Arrays in msgpack-numpy's form (``{"nd": True, "type", "shape",
"data"}``, what GR00T's newest clients send) are decoded too; object arrays never are (no pickle anywhere).

Every bad request — undecodable bytes, an oversized message, a bad API token, an unknown endpoint, a missing
observation key, a wrong shape or dtype, a policy that raises — gets an ``{"error": ...}`` reply and the server
keeps serving. The client raises :class:`PolicyServerError` on such a reply and :class:`PolicyServerTimeout` when
no reply comes within ``timeout_ms`` (a dead server is an error, not a hang), and then resets its REQ socket,
which ZMQ would otherwise leave waiting for the lost reply.
"""

from __future__ import annotations

import functools
import io
import logging
import time
from collections.abc import Mapping
from typing import Any

import msgpack
import numpy as np
import zmq

from gala_exp.contracts.gr00t import batch_first, check_observation, split_batch, stack_actions
from gala_exp.policies.base import BasePolicy, Policy

log = logging.getLogger(__name__)

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "MAX_MESSAGE_BYTES", "PolicyClient", "PolicyServer", "PolicyServerError",
           "PolicyServerTimeout", "packb", "serve", "unpackb"]

DEFAULT_HOST = "127.0.0.1"  # loopback: exposing a policy to a network is an explicit `server.host=0.0.0.0`
DEFAULT_PORT = 5555  # GR00T's default
MAX_MESSAGE_BYTES = 64 * 2**20  # one 256x256 RGB frame is 196 KB; anything near this is a mistake or an attack


# ---------------------------------------------------------------------------------------------------- wire
def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "O":
            raise TypeError("object arrays cannot be sent (np.save would need pickle)")
        buf = io.BytesIO()
        np.save(buf, obj, allow_pickle=False)
        return {"__ndarray_class__": True, "as_npy": buf.getvalue()}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple):
        return list(obj)
    raise TypeError(f"cannot send a {type(obj).__name__}")


def _decode(obj: dict) -> Any:
    if "__ndarray_class__" in obj:
        return np.load(io.BytesIO(obj["as_npy"]), allow_pickle=False)
    nd = obj.get("nd", obj.get(b"nd"))
    if nd is not None and ("type" in obj or b"type" in obj):  # msgpack-numpy's array form
        get = lambda k: obj.get(k, obj.get(k.encode()))
        kind = get("kind")
        if kind in (b"O", "O"):
            raise ValueError("object arrays are not accepted (they would need pickle)")
        dtype = np.dtype(get("type").decode() if isinstance(get("type"), bytes) else get("type"))
        if nd:
            return np.frombuffer(get("data"), dtype=dtype).reshape(get("shape")).copy()
        return np.frombuffer(get("data"), dtype=dtype)[0]
    return obj


def packb(obj: Any) -> bytes:
    """msgpack bytes with ndarrays as GR00T's ``np.save`` dicts."""
    return msgpack.packb(obj, default=_encode, use_bin_type=True)


def unpackb(data: bytes) -> Any:
    """The inverse of :func:`packb` (also reads msgpack-numpy arrays); never unpickles."""
    return msgpack.unpackb(data, object_hook=_decode, raw=False, strict_map_key=False)


# ---------------------------------------------------------------------------------------------------- server
class PolicyServer:
    """Serve ``policy`` on ``tcp://host:port`` (``port=0``: an ephemeral port, read back from :attr:`port`).

    Args:
        policy: a :class:`~gala_exp.policies.base.Policy`.
        api_token: when set, every request must carry ``"api_token": <it>``.
        max_message_bytes: larger requests are answered with an error without being decoded.
        validate: check observations against the policy's modality config before ``get_action``.
    """

    def __init__(self, policy: Policy, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 api_token: str | None = None, max_message_bytes: int = MAX_MESSAGE_BYTES,
                 validate: bool = True) -> None:
        self.policy = policy
        self.api_token = api_token or None
        self.max_message_bytes = int(max_message_bytes)
        self.validate = validate
        self.modality = policy.get_modality_config()
        self.context = zmq.Context()
        self.socket = self.context.socket(zmq.REP)
        self.socket.setsockopt(zmq.LINGER, 0)
        if int(port) == 0:
            self.port = self.socket.bind_to_random_port(f"tcp://{host}")
        else:
            self.socket.bind(f"tcp://{host}:{int(port)}")
            self.port = int(port)
        self.host = host
        self.running = False
        self.stats = {"requests": 0, "errors": 0}
        self._endpoints = {"ping": self._ping, "get_action": self._get_action,
                           "get_modality_config": lambda data: self.modality, "reset": self._reset,
                           "kill": self._kill}

    @property
    def address(self) -> str:
        return f"tcp://{self.host}:{self.port}"

    # -- endpoints
    def _ping(self, data: Any) -> dict:
        return {"status": "ok", "message": "Server is running"}

    def _reset(self, data: Any) -> dict:
        reset = getattr(self.policy, "reset", None)
        options = data.get("options") if isinstance(data, Mapping) else None
        seed = options.get("seed") if isinstance(options, Mapping) else None
        if reset is not None:
            reset() if seed is None else reset(seed=int(seed))
        return {}

    def _kill(self, data: Any) -> dict:
        self.running = False
        return {"status": "ok", "message": "Server is stopping"}

    def _get_action(self, data: Any) -> Any:
        if not isinstance(data, Mapping):
            raise ValueError(f"get_action needs an observation dict as data, got {type(data).__name__}")
        gr00t_n16 = "observation" in data  # {"observation": obs, "options": ...} -> [action, info]
        observation = data["observation"] if gr00t_n16 else data
        if self.validate:
            observation, batch = check_observation(observation, self.modality)
        else:
            batch = None
        if batch is None:
            action = self.policy.get_action(observation)
        elif isinstance(self.policy, BasePolicy):  # B observations, one call
            action = self.policy.get_action_batch(batch_first(observation, batch, self.modality), batch)
        else:
            action = stack_actions([self.policy.get_action(o) for o in split_batch(observation, batch,
                                                                                   self.modality)])
        return [action, {}] if gr00t_n16 else action

    # -- loop
    def handle(self, message: bytes) -> Any:
        """One request's bytes -> the reply object (an ``{"error": ...}`` dict when the request is bad)."""
        self.stats["requests"] += 1
        try:
            if len(message) > self.max_message_bytes:
                raise ValueError(f"message of {len(message)} bytes exceeds the server's limit of "
                                 f"{self.max_message_bytes} bytes (server.max_message_bytes)")
            try:
                request = unpackb(message)
            except Exception as exc:
                raise ValueError(f"undecodable request (expected msgpack with np.save arrays): {exc}") from exc
            if not isinstance(request, Mapping):
                raise ValueError(f"a request is a dict with an 'endpoint', got {type(request).__name__}")
            if self.api_token is not None and request.get("api_token") != self.api_token:
                raise PermissionError("Unauthorized: invalid API token")
            endpoint = request.get("endpoint", "get_action")
            if endpoint not in self._endpoints:
                raise ValueError(f"unknown endpoint {endpoint!r}; this server has {sorted(self._endpoints)}")
            return self._endpoints[endpoint](request.get("data") or {})
        except Exception as exc:  # noqa: BLE001 - reply with it and keep serving
            self.stats["errors"] += 1
            log.warning("request failed: %s: %s", type(exc).__name__, exc)
            return {"error": f"{type(exc).__name__}: {exc}"}

    def serve_forever(self, poll_ms: int = 100) -> None:
        """Answer requests until ``kill`` (or :meth:`stop` from another thread)."""
        self.running = True
        log.info("policy server on %s (%s)", self.address, type(self.policy).__name__)
        while self.running:
            if not self.socket.poll(poll_ms):
                continue
            message = self.socket.recv()
            reply = self.handle(message)
            try:
                out = packb(reply)
            except Exception as exc:  # noqa: BLE001 - a policy returned something unsendable
                self.stats["errors"] += 1
                out = packb({"error": f"unsendable reply: {type(exc).__name__}: {exc}"})
            self.socket.send(out)
        self.close()

    def stop(self) -> None:
        self.running = False

    def close(self) -> None:
        if not self.socket.closed:
            self.socket.close(linger=0)
        self.context.term()


def serve(policy: Policy, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, api_token: str | None = None,
          max_message_bytes: int = MAX_MESSAGE_BYTES, ready_file: str | None = None) -> dict:
    """Build a :class:`PolicyServer`, serve until ``kill``; returns its request counts and uptime.
    ``ready_file``: written with the bound address once listening (lets a test or a script wait for it)."""
    server = PolicyServer(policy, host=host, port=port, api_token=api_token, max_message_bytes=max_message_bytes)
    print(f"policy server ({type(policy).__name__}) listening on {server.address}; stop it with the `kill` "
          f"endpoint", flush=True)
    if ready_file:
        from pathlib import Path

        Path(ready_file).write_text(server.address)
    start = time.time()
    server.serve_forever()
    return {**server.stats, "seconds": time.time() - start, "address": server.address}


# ---------------------------------------------------------------------------------------------------- client
class PolicyServerError(RuntimeError):
    """The server answered ``{"error": ...}``."""


class PolicyServerTimeout(TimeoutError):
    """No reply within the client's timeout: the server is down, busy or unreachable."""


class PolicyClient:
    """REQ client of a :class:`PolicyServer` (or of GR00T's own server): a :class:`Policy` itself, so the
    evaluator runs the same code in-process and over the wire.

    ``timeout_ms`` bounds every send and receive; on a timeout the socket is rebuilt and
    :class:`PolicyServerTimeout` raised. ``gr00t_envelope``: "n1.6" sends ``{"observation": obs, "options":
    None}`` (the default), "n1.5" the bare observation.
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, timeout_ms: int = 15000,
                 api_token: str | None = None, gr00t_envelope: str = "n1.6") -> None:
        if gr00t_envelope not in ("n1.5", "n1.6"):
            raise ValueError(f"gr00t_envelope is 'n1.5' or 'n1.6', got {gr00t_envelope!r}")
        self.host, self.port, self.timeout_ms = host, int(port), int(timeout_ms)
        self.api_token, self.envelope = api_token, gr00t_envelope
        self.context = zmq.Context()
        self.socket = None
        self._modality: dict | None = None
        self._connect()

    @property
    def address(self) -> str:
        return f"tcp://{self.host}:{self.port}"

    def _connect(self) -> None:
        if self.socket is not None:
            self.socket.close(linger=0)
        self.socket = self.context.socket(zmq.REQ)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.RCVTIMEO, self.timeout_ms)
        self.socket.setsockopt(zmq.SNDTIMEO, self.timeout_ms)
        self.socket.connect(self.address)

    def call(self, endpoint: str, data: Any = None) -> Any:
        """Send one request, return the decoded reply; raises PolicyServerError / PolicyServerTimeout."""
        request: dict[str, Any] = {"endpoint": endpoint}
        if data is not None:
            request["data"] = data
        if self.api_token:
            request["api_token"] = self.api_token
        payload = packb(request)
        try:
            self.socket.send(payload)
            reply = self.socket.recv()
        except zmq.error.Again:
            self._connect()  # the REQ socket is stuck waiting for the lost reply: start over
            raise PolicyServerTimeout(f"no reply from the policy server at {self.address} to {endpoint!r} within "
                                      f"{self.timeout_ms} ms: is it running (python run.py experiment=serve_policy "
                                      f"server.port={self.port})?") from None
        response = unpackb(reply)
        if isinstance(response, Mapping) and "error" in response:
            raise PolicyServerError(f"policy server at {self.address}: {response['error']}")
        return response

    def ping(self) -> bool:
        """True when the server answers within the timeout."""
        try:
            self.call("ping")
            return True
        except PolicyServerTimeout:
            return False

    def get_modality_config(self) -> dict:
        if self._modality is None:
            self._modality = self.call("get_modality_config")
        return self._modality

    def reset(self, seed: int | None = None) -> None:
        """GR00T's ``reset`` endpoint; ``seed`` travels as ``options.seed`` (our servers re-seed the policy)."""
        self.call("reset", {"options": None if seed is None else {"seed": int(seed)}})

    def __reduce__(self):  # a worker process gets its own connection to the same server
        return (functools.partial(PolicyClient, self.host, self.port, timeout_ms=self.timeout_ms,
                                  api_token=self.api_token, gr00t_envelope=self.envelope), ())

    def get_action(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if self.envelope == "n1.6":
            action, _info = self.call("get_action", {"observation": dict(observation), "options": None})
            return action
        return self.call("get_action", dict(observation))

    def kill_server(self) -> None:
        self.call("kill")

    def close(self) -> None:
        if self.socket is not None and not self.socket.closed:
            self.socket.close(linger=0)
        self.context.term()

    def __enter__(self) -> PolicyClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
