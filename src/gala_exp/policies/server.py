"""A GR00T-compatible policy server and its client: ZMQ REQ/REP over TCP, msgpack, ndarrays as ``np.save`` bytes.

Light on purpose (numpy, pyzmq, msgpack and the stdlib): the client half runs inside RoboCasa's own environment
(:mod:`gala_exp.eval.robocasa`), and the server runs any :class:`~gala_exp.policies.base.Policy`.

Wire format, by GR00T generation (``gr00t/eval/service.py`` in N1.5, ``gr00t/policy/server_client.py`` in N1.6 and
today's main)::

    request  = msgpack({"endpoint": "get_action", "data": {...}, "api_token": "..."?})     one ZMQ frame
    ndarray  n1.5: {"__ndarray_class__": True, "as_npy": <np.save(..., allow_pickle=False) bytes>}
             main: msgpack-numpy's {b"nd": True, b"type": "<f4", b"kind": b"", b"shape": [...], b"data": <bytes>}
    ModalityConfig  n1.5: {"__ModalityConfig_class__": True, "as_json": <JSON string>}
                    main: {"__ModalityConfig__": True, "as_json": {"delta_indices": [...], "modality_keys": [...]}}
    reply    = msgpack(result)  or  msgpack({"error": "<what went wrong>"})

The server decides each reply's encoding from its request (:data:`WIRES`): the encoding of the request's arrays,
else "main" for N1.6's envelope, else the last one a request showed (``ping`` and ``get_modality_config`` carry
none), else ``default_wire``. Endpoints: ``ping`` -> ``{"status": "ok", ...}``; ``get_modality_config`` -> the
policy's modality config (as ModalityConfig markers); ``get_action`` -> the action chunk (float32); ``reset``;
``kill`` -> replies, then the server stops. ``get_action`` takes both envelopes: N1.6's ``data = {"observation": obs,
"options": ...}`` (answered ``[action, info]``) and N1.5's ``data = obs`` (answered ``action``); flat or nested
observations, one env or a (B, T, ...) batch (one forward pass for B), RoboCasa's raw camera key as an alias
(:mod:`gala_exp.contracts.gr00t`). Object arrays are never decoded (no pickle anywhere).

Every bad request — a multipart message, undecodable bytes, an oversized message, a bad API token, an unknown
endpoint, a missing observation key, a wrong shape or dtype, a policy that raises — gets an ``{"error": ...}`` reply
and the server keeps serving (a message over 4x the size limit is dropped by ZMQ itself, its sender disconnected). The client raises :class:`PolicyServerError` on such a reply and :class:`PolicyServerTimeout` when
no reply comes within ``timeout_ms`` (a dead server is an error, not a hang), and then resets its REQ socket,
which ZMQ would otherwise leave waiting for the lost reply.
"""

from __future__ import annotations

import functools
import io
import json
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

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "MAX_MESSAGE_BYTES", "WIRES", "PolicyClient", "PolicyServer",
           "PolicyServerError", "PolicyServerTimeout", "add_batch_axes", "is_modality_config", "packb", "serve",
           "strip_batch_axis", "unpackb", "unpackb_wire"]

DEFAULT_HOST = "127.0.0.1"  # loopback: exposing a policy to a network is an explicit `server.host=0.0.0.0`
DEFAULT_PORT = 5555  # GR00T's default
MAX_MESSAGE_BYTES = 64 * 2**20  # one 256x256 RGB frame is 196 KB; anything near this is a mistake or an attack


# ---------------------------------------------------------------------------------------------------- wire
#: the two array/config encodings GR00T has used: "n1.5" (np.save bytes) and "main" (msgpack-numpy, N1.6 and today's
#: main). A reply goes out in the encoding its request came in (:meth:`PolicyServer.handle`).
WIRES = ("n1.5", "main")


def _marker_get(obj: Mapping, key: str) -> Any:
    return obj.get(key, obj.get(key.encode()))


def _modality_out(obj: Mapping[str, Any], wire: str) -> dict:
    """One modality's config as GR00T's ModalityConfig marker of ``wire``: GR00T's own fields inside ``as_json``
    (its decoders build ModalityConfig(**fields) from them, and main's dataclass refuses unknown ones), our
    ``shapes`` beside it (GR00T's decoders ignore a sibling key; ours merges it back)."""
    fields = {k: list(obj[k]) for k in ("delta_indices", "modality_keys") if k in obj}
    extra = {k: v for k, v in obj.items() if k not in fields}
    if wire == "n1.5":
        return {"__ModalityConfig_class__": True, "as_json": json.dumps(fields), **extra}
    return {"__ModalityConfig__": True, "as_json": fields, **extra}


def is_modality_config(obj: Any) -> bool:
    """A modality config of ours: ``{"video": {"modality_keys": [...], "delta_indices": [...]}, ...}``."""
    return (isinstance(obj, Mapping) and bool(obj) and all(
        isinstance(v, Mapping) and "modality_keys" in v and "delta_indices" in v for v in obj.values()))


@functools.lru_cache(maxsize=None)
def _encoder(wire: str):
    """The msgpack ``default`` hook of ``wire``, built once per wire (packb runs on every reply)."""
    if wire not in WIRES:
        raise ValueError(f"wire is one of {WIRES}, got {wire!r}")
    if wire == "main":
        try:
            import msgpack_numpy
        except ImportError as exc:  # pragma: no cover - a dependency of the project; RoboCasa's env may lack it
            raise ImportError("the 'main' wire (GR00T N1.6 / main) encodes arrays with msgpack-numpy: "
                              "pip install 'msgpack-numpy>=0.4.8'") from exc

    def encode(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            if obj.dtype.kind == "O":
                raise TypeError("object arrays cannot be sent (they would need pickle)")
            if wire == "main":
                return msgpack_numpy.encode(np.ascontiguousarray(obj))
            buf = io.BytesIO()
            np.save(buf, obj, allow_pickle=False)
            return {"__ndarray_class__": True, "as_npy": buf.getvalue()}
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, tuple):
            return list(obj)
        raise TypeError(f"cannot send a {type(obj).__name__}")

    return encode


class _Decoder:
    """msgpack object hook for both encodings; records which one the message used (``seen``)."""

    def __init__(self) -> None:
        self.seen: set[str] = set()

    def __call__(self, obj: dict) -> Any:
        if "__ndarray_class__" in obj or b"__ndarray_class__" in obj:
            self.seen.add("n1.5")
            return np.load(io.BytesIO(_marker_get(obj, "as_npy")), allow_pickle=False)
        for marker, wire in (("__ModalityConfig_class__", "n1.5"), ("__ModalityConfig__", "main")):
            if marker in obj or marker.encode() in obj:
                self.seen.add(wire)
                fields = _marker_get(obj, "as_json")
                fields = json.loads(fields) if isinstance(fields, (str, bytes)) else dict(fields or {})
                extra = {k: v for k, v in obj.items() if k not in (marker, marker.encode(), "as_json", b"as_json")}
                return {**fields, **extra}
        nd = _marker_get(obj, "nd")
        if nd is not None and _marker_get(obj, "type") is not None:  # msgpack-numpy's array form
            self.seen.add("main")
            kind, dtype = _marker_get(obj, "kind"), _marker_get(obj, "type")
            dtype = np.dtype(dtype.decode() if isinstance(dtype, bytes) else dtype)
            if kind in (b"O", "O") or dtype.kind == "O":
                raise ValueError("object arrays are not accepted (they would need pickle)")
            if kind in (b"V", "V"):
                raise ValueError("structured arrays are not accepted")
            if nd:
                return np.frombuffer(_marker_get(obj, "data"), dtype=dtype).reshape(_marker_get(obj, "shape")).copy()
            return np.frombuffer(_marker_get(obj, "data"), dtype=dtype)[0]
        return obj


def packb(obj: Any, wire: str = "n1.5") -> bytes:
    """msgpack bytes in ``wire``'s encoding: ndarrays as np.save dicts ("n1.5") or msgpack-numpy's form ("main");
    a modality config (:func:`is_modality_config`) as that generation's ModalityConfig markers."""
    if is_modality_config(obj):
        obj = {k: _modality_out(v, wire) for k, v in obj.items()}
    return msgpack.packb(obj, default=_encoder(wire), use_bin_type=True)


def unpackb_wire(data: bytes) -> tuple[Any, str | None]:
    """Decode either encoding (never unpickles); returns ``(object, wire)``, ``wire`` the encoding its arrays or
    markers used (None when it had none; ValueError when it mixes both)."""
    dec = _Decoder()
    obj = msgpack.unpackb(data, object_hook=dec, raw=False, strict_map_key=False)
    if len(dec.seen) > 1:
        raise ValueError("the message mixes np.save (GR00T N1.5) and msgpack-numpy (N1.6 / main) arrays")
    return obj, next(iter(dec.seen), None)


def unpackb(data: bytes) -> Any:
    """The inverse of :func:`packb` for either wire."""
    return unpackb_wire(data)[0]


# ---------------------------------------------------------------------------------------------------- server
class PolicyServer:
    """Serve ``policy`` on ``tcp://host:port`` (``port=0``: an ephemeral port, read back from :attr:`port`).

    Args:
        policy: a :class:`~gala_exp.policies.base.Policy`.
        api_token: when set, every request must carry ``"api_token": <it>``.
        max_message_bytes: larger requests are answered with an error without being decoded.
        validate: check observations against the policy's modality config before ``get_action``.
        default_wire: the reply encoding for a request that shows none (no arrays, no N1.6 envelope: ``ping``,
            ``get_modality_config``) before any request has shown one; after that, the last one shown.
    """

    def __init__(self, policy: Policy, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 api_token: str | None = None, max_message_bytes: int = MAX_MESSAGE_BYTES,
                 validate: bool = True, default_wire: str = "main") -> None:
        if default_wire not in WIRES:
            raise ValueError(f"default_wire is one of {WIRES}, got {default_wire!r}")
        self.policy = policy
        self.default_wire = self._wire = default_wire
        self.api_token = api_token or None
        self.max_message_bytes = int(max_message_bytes)
        self.validate = validate
        self.modality = policy.get_modality_config()
        self.context = zmq.Context()
        self.socket = self.context.socket(zmq.REP)
        self.socket.setsockopt(zmq.LINGER, 0)
        self.socket.setsockopt(zmq.MAXMSGSIZE, 4 * self.max_message_bytes)  # never buffer an absurd message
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
        """GR00T's reply, plus what is served (GR00T's clients read only ``status``)."""
        from gala_exp.contracts.rollout import describe_policy

        return {"status": "ok", "message": "Server is running", "policy": describe_policy(self.policy)}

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
        options = data.get("options") if gr00t_n16 else None  # may carry the queries' identities (keyed draws)
        if self.validate:
            observation, batch = check_observation(observation, self.modality)
        else:
            batch = None
        if batch is None:
            action = (self.policy.get_action(observation, options) if isinstance(self.policy, BasePolicy)
                      else self.policy.get_action(observation))
        elif isinstance(self.policy, BasePolicy):  # B observations, one call
            action = self.policy.get_action_batch(batch_first(observation, batch, self.modality), batch, options)
        else:
            action = stack_actions([self.policy.get_action(o) for o in split_batch(observation, batch,
                                                                                   self.modality)])
        action = {k: (np.asarray(v, np.float32) if np.asarray(v).dtype.kind == "f" else v)
                  for k, v in action.items()}  # GR00T's clients read float32 chunks
        return [action, {}] if gr00t_n16 else action

    # -- loop
    def handle(self, message: bytes | list[bytes]) -> Any:
        """One request's bytes (or frames) -> the reply object (an ``{"error": ...}`` dict when the request is
        bad); :attr:`reply_wire` is then the encoding to send it in."""
        self.stats["requests"] += 1
        try:
            if isinstance(message, list):
                if len(message) != 1:
                    raise ValueError(f"a request is one ZMQ frame, got a multipart message of {len(message)}")
                message = message[0]
            if len(message) > self.max_message_bytes:
                raise ValueError(f"message of {len(message)} bytes exceeds the server's limit of "
                                 f"{self.max_message_bytes} bytes (server.max_message_bytes)")
            try:
                request, wire = unpackb_wire(message)
            except Exception as exc:
                raise ValueError(f"undecodable request (expected msgpack with np.save or msgpack-numpy arrays): "
                                 f"{exc}") from exc
            if not isinstance(request, Mapping):
                raise ValueError(f"a request is a dict with an 'endpoint', got {type(request).__name__}")
            data = request.get("data")
            if wire is None and isinstance(data, Mapping) and ("observation" in data or "options" in data):
                wire = "main"  # N1.6's envelope, no arrays in it (reset)
            if wire is not None:
                self._wire = wire
            if self.api_token is not None and request.get("api_token") != self.api_token:
                raise PermissionError("Unauthorized: invalid API token")
            endpoint = request.get("endpoint", "get_action")
            if not isinstance(endpoint, str) or endpoint not in self._endpoints:
                raise ValueError(f"unknown endpoint {endpoint!r}; this server has {sorted(self._endpoints)}")
            return self._endpoints[endpoint](data or {})
        except Exception as exc:  # noqa: BLE001 - reply with it and keep serving
            self.stats["errors"] += 1
            log.warning("request failed: %s: %s", type(exc).__name__, exc)
            return {"error": f"{type(exc).__name__}: {exc}"}

    @property
    def reply_wire(self) -> str:
        """The encoding of the next reply: the last request's, or the last one shown, or ``default_wire``."""
        return self._wire

    def reply_bytes(self, reply: Any) -> bytes:
        """``reply`` in :attr:`reply_wire`; an unsendable one becomes an error reply."""
        try:
            return packb(reply, self.reply_wire)
        except Exception as exc:  # noqa: BLE001 - a policy returned something unsendable
            self.stats["errors"] += 1
            return packb({"error": f"unsendable reply: {type(exc).__name__}: {exc}"}, self.reply_wire)

    def serve_forever(self, poll_ms: int = 100) -> None:
        """Answer requests until ``kill`` (or :meth:`stop` from another thread). Whatever arrives — a multipart
        message, bytes that are not msgpack, a reply that cannot be sent — the loop answers or drops it and
        goes on serving."""
        self.running = True
        log.info("policy server on %s (%s)", self.address, type(self.policy).__name__)
        while self.running:
            try:
                if not self.socket.poll(poll_ms):
                    continue
                frames = self.socket.recv_multipart()  # all frames: a REP socket replies to the whole message
                self.socket.send(self.reply_bytes(self.handle(frames)))
            except zmq.ZMQError as exc:  # a peer gone mid-exchange: drop it and keep serving
                if self.socket.closed:
                    break
                self.stats["errors"] += 1
                log.warning("dropped a request: %s", exc)
        self.close()

    def stop(self) -> None:
        self.running = False

    def close(self) -> None:
        if not self.socket.closed:
            self.socket.close(linger=0)
        self.context.term()


def serve(policy: Policy, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, api_token: str | None = None,
          max_message_bytes: int = MAX_MESSAGE_BYTES, ready_file: str | None = None,
          default_wire: str = "main") -> dict:
    """Build a :class:`PolicyServer`, serve until ``kill``; returns its request counts and uptime.
    ``ready_file``: written with the bound address once listening (lets a test or a script wait for it)."""
    server = PolicyServer(policy, host=host, port=port, api_token=api_token, max_message_bytes=max_message_bytes,
                          default_wire=default_wire)
    print(f"policy server ({type(policy).__name__}) listening on {server.address}; stop it with the `kill` "
          f"endpoint", flush=True)
    if ready_file:
        from pathlib import Path

        Path(ready_file).write_text(server.address)
    start = time.time()
    server.serve_forever()
    return {**server.stats, "seconds": time.time() - start, "address": server.address}


# ---------------------------------------------------------------------------------------------------- client
def _lead_axes(observation: Mapping[str, Any]) -> int:
    """How many of N1.6's (B, T) axes one env's observation lacks: 2 for frames (H, W, 3) / states (d,), 1 for a
    (T, ...) one, 0 for a batch already (B, T, H, W, 3) — read from the frames, else from the states."""
    frames = [v for v in observation.values() if isinstance(v, np.ndarray) and v.dtype == np.uint8 and v.ndim >= 3]
    if frames:
        return max(0, 5 - frames[0].ndim)
    states = [v for k, v in observation.items() if isinstance(v, np.ndarray) and k.startswith("state.")]
    return max(0, 3 - states[0].ndim) if states else 2


def add_batch_axes(observation: Mapping[str, Any]) -> tuple[dict[str, Any], int]:
    """An observation -> GR00T N1.6's (B, T, ...) form: one env's arrays get ``(1, 1)`` (or ``(1,)`` with a time
    axis already) in front, float ones as float32, strings become ``[s]``; a batch passes (float32 still).
    Returns the observation and the number of axes added."""
    lead = _lead_axes(observation)
    out: dict[str, Any] = {}
    for k, v in observation.items():
        if isinstance(v, str):
            out[k] = [v]
        elif isinstance(v, np.ndarray):
            v = v.astype(np.float32) if v.dtype.kind == "f" else v
            out[k] = v.reshape((1,) * lead + v.shape)
        else:
            out[k] = v
    return out, lead


def strip_batch_axis(action: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """A (1, horizon, d) reply -> (horizon, d) chunks; a reply already unbatched (horizon, d) passes. Any other
    batch size is an error (one env asked)."""
    out = {}
    for k, v in action.items():
        v = np.asarray(v)
        if v.ndim == 3:
            if v.shape[0] != 1:
                raise PolicyServerError(f"{k}: a reply for one env has batch 1, got shape {tuple(v.shape)}")
            v = v[0]
        out[k] = v
    return out


class PolicyServerError(RuntimeError):
    """The server answered ``{"error": ...}``."""


class PolicyServerTimeout(TimeoutError):
    """No reply within the client's timeout: the server is down, busy or unreachable."""


class PolicyClient:
    """REQ client of a :class:`PolicyServer` (or of GR00T's own server): a :class:`Policy` itself, so the
    evaluator runs the same code in-process and over the wire.

    ``timeout_ms`` bounds every send and receive; on a timeout the socket is rebuilt and
    :class:`PolicyServerTimeout` raised. ``gr00t_envelope``, the GR00T generation to speak:

    - "n1.6" (default) and "main": msgpack-numpy arrays, ``{"observation": obs, "options": None}`` with every value
      given (B=1, T=1) axes (frames uint8 (1, 1, H, W, 3), states float32 (1, 1, d), the instruction a list of one
      string) and, after ``reset(seed)``, ``options = {"episode_seed": seed, "query": i}`` (what keys a stochastic
      policy's draws, :mod:`gala_exp.policies.base`: a served evaluation with many workers reproduces an in-process
      one), answered ``[action, info]`` with (1, horizon, d) arrays, returned as (horizon, d). The two are one
      wire (``gr00t/policy/server_client.py`` is shared by both); "main" is accepted as its name today.
    - "n1.5": np.save arrays, the bare observation as sent, answered with the bare action dict (no options: the
      server-side policy counts queries itself, so interleaved episodes share its counters).
    """

    ENVELOPES = ("n1.5", "n1.6", "main")

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *, timeout_ms: int = 15000,
                 api_token: str | None = None, gr00t_envelope: str = "n1.6") -> None:
        if gr00t_envelope not in self.ENVELOPES:
            raise ValueError(f"gr00t_envelope is one of {self.ENVELOPES}, got {gr00t_envelope!r}")
        self.host, self.port, self.timeout_ms = host, int(port), int(timeout_ms)
        self.api_token, self.envelope = api_token, gr00t_envelope
        self.wire = "n1.5" if gr00t_envelope == "n1.5" else "main"
        self.context = zmq.Context()
        self.socket = None
        self._modality: dict | None = None
        self._episode: int | None = None
        self._query = 0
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
        payload = packb(request, self.wire)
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

    def describe(self) -> dict[str, Any]:
        """For the records: where the policy is served, over which envelope, and what the server says it serves
        (our servers answer ``ping`` with it; GR00T's do not)."""
        out: dict[str, Any] = {"served_at": self.address, "envelope": self.envelope}
        try:
            reply = self.call("ping")
        except (PolicyServerError, PolicyServerTimeout):
            return out
        if isinstance(reply, Mapping) and isinstance(reply.get("policy"), Mapping):
            out["server_policy"] = dict(reply["policy"])
            if "sha256" in reply["policy"]:
                out["sha256"] = reply["policy"]["sha256"]
        return out

    def get_modality_config(self) -> dict:
        if self._modality is None:
            self._modality = self.call("get_modality_config")
        return self._modality

    def reset(self, seed: int | None = None) -> None:
        """GR00T's ``reset`` endpoint; ``seed`` travels as ``options.seed`` (our servers re-seed the policy), and
        keys the queries that follow (:meth:`get_action`)."""
        self._episode, self._query = (None if seed is None else int(seed)), 0
        self.call("reset", {"options": None if seed is None else {"seed": int(seed)}})

    def __reduce__(self):  # a worker process gets its own connection to the same server
        return (functools.partial(PolicyClient, self.host, self.port, timeout_ms=self.timeout_ms,
                                  api_token=self.api_token, gr00t_envelope=self.envelope), ())

    def get_action(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]:
        if self.envelope == "n1.5":
            return self.call("get_action", dict(observation))
        obs, added = add_batch_axes(observation)
        options = None
        if added and self._episode is not None:  # one env of ours: the query's identity keys the policy's draws
            options = {"episode_seed": self._episode, "query": self._query}
            self._query += 1
        reply = self.call("get_action", {"observation": obs, "options": options})
        if not (isinstance(reply, (list, tuple)) and len(reply) == 2 and isinstance(reply[0], Mapping)):
            raise PolicyServerError(f"policy server at {self.address}: expected [action, info] to a "
                                    f"{self.envelope} get_action, got {type(reply).__name__}")
        return strip_batch_axis(reply[0]) if added else dict(reply[0])

    def kill_server(self) -> None:
        self.call("kill")

    def close(self) -> None:
        if self.socket is not None and not self.socket.closed:
            self.socket.close(linger=0)
        if not self.context.closed:
            self.context.term()

    def __del__(self) -> None:  # a client dropped unclosed must not hang the interpreter in ZMQ's context term
        try:
            self.close()
        except Exception:  # noqa: BLE001 - interpreter shutdown
            pass

    def __enter__(self) -> PolicyClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
