"""The policy interface and the light policies (random, constant, replay). numpy only — this module runs inside
RoboCasa's own environment too. The observation/action contract is :mod:`gala_exp.contracts.gr00t`'s.

GR00T's shape (``gr00t/policy/policy.py``): :meth:`BasePolicy.get_action` validates around
:meth:`BasePolicy._get_action`, which computes on a **batch, B first**::

    get_action(observation)            one env: video (H, W, 3), state.<part> (d,), instruction str
                                       or GR00T's batched form: (B, 1, H, W, 3), (B, 1, d), [str] * B
      -> check_observation             what the policy reads (:meth:`reads`), the batch size
      -> batch_first                   video (B, H, W, 3) uint8, state.<part> (B, d), instruction [str] * B
      -> _get_action(batch, B)         {"action.<part>": (B, 16, d) float32}
      -> check_action                  every action key, (B, horizon, d), finite
      -> one env: {"action.<part>": (16, d)};  batched: (B, 16, d)

So the server answers B observations with one call (:meth:`get_action_batch`), the in-process rollout one
observation at a time, through the same interface. ``reset(seed=...)`` is called at the start of each episode with
the episode's seed, so a stochastic policy is reproducible per episode whatever the order or the worker.

**Keyed randomness.** A stochastic policy draws each query's randomness from :meth:`BasePolicy.query_seeds`: one
seed per env of the call, a function of (the policy's ``seed``, the episode's seed, the query's index in its
episode) only — never of a stream shared across episodes. In process the policy counts its queries since
``reset``; over the wire our client sends the pair as ``options = {"episode_seed": s, "query": q}`` (lists for a
batch), so a served evaluation with many workers, whose episodes interleave on one server-side policy, draws
exactly what an in-process one does. A request without them (a foreign client) counts on the policy's own
counters, as in process. A batch without keys is B consecutive queries of the current episode.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import numpy as np

from gala_exp.contracts.gr00t import ACTION_HORIZON, batch_first, check_observation, gr1_modality_config
from gala_exp.contracts.gr1 import BODY_PARTS

__all__ = ["QUERY_KEYS", "BasePolicy", "ConstantPolicy", "Policy", "RandomPolicy", "ReplayPolicy", "query_seed"]


@runtime_checkable
class Policy(Protocol):
    """Anything the server (or the in-process evaluator) can query: ``get_action(observation)`` returns
    ``{"action.<part>": (16, d) float32}`` for every action key of ``get_modality_config()`` (``(B, 16, d)`` for a
    batched observation); ``reset(seed=...)`` starts an episode. :class:`BasePolicy` implements it; the scripted
    experts (:mod:`gala_exp.envs.experts`) and the server's client speak it without subclassing."""

    def get_action(self, observation: Mapping[str, Any]) -> dict[str, np.ndarray]: ...

    def get_modality_config(self) -> dict[str, Any]: ...

    def reset(self, seed: int | None = None) -> None: ...


#: the request options that carry a query's identity (module docstring: keyed randomness)
QUERY_KEYS = ("episode_seed", "query")


def query_seed(policy_seed: int, episode_seed: int | None, query: int) -> int:
    """The seed of one query's randomness: depends only on the three values (None: no episode started)."""
    ep = 0 if episode_seed is None else int(episode_seed) + 1
    return int(np.random.SeedSequence([int(policy_seed), ep, int(query)]).generate_state(1)[0])


class BasePolicy:
    """A policy that computes on B-first batches (module docstring). Subclasses implement
    :meth:`get_modality_config` and :meth:`_get_action`; :meth:`reads` narrows what is validated (default: every
    video, state and language key of the modality config). A stochastic one draws from :meth:`query_seeds` and
    calls ``super().reset(seed)`` from its own ``reset``."""

    seed: int = 0
    _episode: int | None = None
    _query: int = 0
    _keys: list[tuple[int | None, int]] = [(None, 0)]

    def get_modality_config(self) -> dict[str, Any]:
        raise NotImplementedError

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: its seed keys the randomness of the queries that follow, counted from 0."""
        self._episode, self._query = (None if seed is None else int(seed)), 0

    def _take_keys(self, options: Mapping[str, Any] | None, size: int) -> None:
        """The (episode seed, query) of each env of this call: from ``options`` when it carries them, else the
        policy's own counters (then advanced by ``size``)."""
        if isinstance(options, Mapping) and all(k in options for k in QUERY_KEYS):
            eps, qs = options["episode_seed"], options["query"]
            eps = list(eps) if isinstance(eps, (list, tuple, np.ndarray)) else [eps] * size
            qs = list(qs) if isinstance(qs, (list, tuple, np.ndarray)) else [qs] * size
            if len(eps) != size or len(qs) != size:
                raise ValueError(f"options: episode_seed and query need one value per env ({size}), got "
                                 f"{len(eps)} and {len(qs)}")
            try:
                self._keys = [(None if e is None else int(e), int(q)) for e, q in zip(eps, qs)]
            except (TypeError, ValueError) as exc:
                raise ValueError(f"options: episode_seed and query must be integers, got {eps!r}, {qs!r}") from exc
            return
        self._keys = [(self._episode, self._query + i) for i in range(size)]
        self._query += size

    def query_seeds(self) -> list[int]:
        """One seed per env of the current call (module docstring: keyed randomness)."""
        return [query_seed(self.seed, e, q) for e, q in self._keys]

    def reads(self) -> dict[str, Any]:
        """The part of the modality config the policy reads (and :meth:`check_observation` requires)."""
        return self.get_modality_config()

    def check_observation(self, observation: Mapping[str, Any]) -> tuple[dict[str, Any], int | None]:
        """``(observation, batch)``: batch None for one env, else B
        (:func:`gala_exp.contracts.gr00t.check_observation`).

        The keys of :meth:`reads` are required; the other keys of the modality config that are present are checked
        too, so that a policy reading nothing still sees a batched request as one."""
        reads = self.reads()
        if reads == self.get_modality_config():
            return check_observation(observation, reads)
        return check_observation(observation, _present(self.get_modality_config(), reads, observation))

    def check_action(self, action: Mapping[str, np.ndarray], batch: int) -> None:
        """Every action key of the modality config, each ``(batch, horizon, d)`` (ValueError) and finite
        (FloatingPointError)."""
        spec = self.get_modality_config()["action"]
        horizon = len(spec["delta_indices"])
        missing = [k for k in spec["modality_keys"] if k not in action]
        if missing:
            raise ValueError(f"{type(self).__name__}: the action lacks {missing}")
        for k in spec["modality_keys"]:
            v = np.asarray(action[k])
            want = (batch, horizon, *spec.get("shapes", {}).get(k, [v.shape[-1]]))
            if v.shape != want:
                raise ValueError(f"{type(self).__name__}: {k} has shape {v.shape}, expected {want}")
            if not np.all(np.isfinite(v)):
                raise FloatingPointError(f"{type(self).__name__}: {k} is not finite")

    def get_action_batch(self, batch: Mapping[str, Any], size: int,
                         options: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
        """A B-first batch (:func:`gala_exp.contracts.gr00t.batch_first`) -> ``{"action.<part>": (B, 16, d)}``;
        ``options`` may carry the queries' identities (:data:`QUERY_KEYS`)."""
        self._take_keys(options, size)
        out = self._get_action(batch, size)
        self.check_action(out, size)
        return out

    def get_action(self, observation: Mapping[str, Any],
                   options: Mapping[str, Any] | None = None) -> dict[str, np.ndarray]:
        obs, batch = self.check_observation(observation)
        out = self.get_action_batch(batch_first(obs, batch, self.get_modality_config()), 1 if batch is None else batch,
                                    options)
        return out if batch is not None else {k: v[0] for k, v in out.items()}

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        raise NotImplementedError


def _present(modality: Mapping[str, Any], reads: Mapping[str, Any], observation: Mapping[str, Any]) -> dict:
    """``modality`` narrowed to the keys ``reads`` requires plus those of ``observation`` (flat or GR00T-nested)."""
    have = set(observation) | {f"{k}.{kk}" for k, v in observation.items() if isinstance(v, Mapping) for kk in v}
    out = {}
    for group in ("video", "state", "language"):
        spec = dict(modality.get(group, {}))
        need = set(reads.get(group, {}).get("modality_keys", []))
        spec["modality_keys"] = [k for k in spec.get("modality_keys", []) if k in need or k in have]
        out[group] = spec
    return out


def _limits(limits: Mapping[str, Any], parts: Mapping[str, int]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for p, d in parts.items():
        if p not in limits:
            raise ValueError(f"no joint limits for {p!r} (have {sorted(limits)})")
        lo, hi = (np.broadcast_to(np.asarray(x, np.float64), (d,)) for x in limits[p])
        if np.any(hi < lo):
            raise ValueError(f"{p}: an upper limit is below its lower limit ({lo} > {hi})")
        out[p] = (lo, hi)
    return out


class _BlindPolicy(BasePolicy):
    """A control that reads no observation: nothing is required of it (the modality config still says what it
    answers)."""

    parts: dict[str, int]
    horizon: int

    def get_modality_config(self) -> dict[str, Any]:
        return gr1_modality_config(self.parts, horizon=self.horizon)

    def reads(self) -> dict[str, Any]:
        return {}


class RandomPolicy(_BlindPolicy):
    """Uniform absolute joint targets within ``joint_limits`` (``{part: [low, high]}``, scalars or per joint),
    independently per step of the chunk: the near-zero control of App. C's success rates."""

    def __init__(self, joint_limits: Mapping[str, Any], *, parts: Mapping[str, int] | None = None, seed: int = 0,
                 horizon: int = ACTION_HORIZON) -> None:
        self.parts = dict(BODY_PARTS if parts is None else parts)
        self.limits = _limits(joint_limits, self.parts)
        self.seed, self.horizon = int(seed), int(horizon)

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        # each env from its query's own seed (keyed randomness), drawing its parts in turn
        rngs = [np.random.default_rng(s) for s in self.query_seeds()]
        chunks = [{p: rng.uniform(lo, hi, size=(self.horizon, len(lo))).astype(np.float32)
                   for p, (lo, hi) in self.limits.items()} for rng in rngs]
        return {f"action.{p}": np.stack([c[p] for c in chunks]) for p in self.limits}


class ConstantPolicy(_BlindPolicy):
    """The same target every step (``{part: value or (d,) list}``; default zeros): a stand-still control."""

    def __init__(self, targets: Mapping[str, Any] | None = None, *, parts: Mapping[str, int] | None = None,
                 horizon: int = ACTION_HORIZON) -> None:
        self.parts = dict(BODY_PARTS if parts is None else parts)
        targets = dict(targets or {})
        self.targets = {p: np.broadcast_to(np.asarray(targets.get(p, 0.0), np.float32), (d,)).copy()
                        for p, d in self.parts.items()}
        self.horizon = int(horizon)
        self.calls = 0  # observations answered

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        self.calls += size
        return {f"action.{p}": np.tile(v, (size, self.horizon, 1)) for p, v in self.targets.items()}


class ReplayPolicy(_BlindPolicy):
    """Replays recorded action sequences ``{part: (T, d)}`` (or an ``.npz`` with ``action.<part>`` arrays) chunk
    by chunk from the start of each episode; past the end it holds the last action. For tests and for replaying a
    demonstration through the server (each observation of a batch takes the next chunk)."""

    def __init__(self, actions: Mapping[str, Any] | str, *, horizon: int = ACTION_HORIZON) -> None:
        if isinstance(actions, str):
            with np.load(actions) as f:
                actions = {k.removeprefix("action."): f[k] for k in f.files}
        self.actions = {p: np.asarray(a, np.float32).reshape(len(a), -1) for p, a in actions.items()}
        lengths = {len(a) for a in self.actions.values()}
        if len(lengths) != 1 or 0 in lengths:
            raise ValueError(f"replayed actions need one non-zero length for every part, got {lengths}")
        self.parts = {p: a.shape[1] for p, a in self.actions.items()}
        self.horizon, self.t = int(horizon), 0

    def reset(self, seed: int | None = None) -> None:
        self.t = 0

    def _get_action(self, batch: Mapping[str, Any], size: int) -> dict[str, np.ndarray]:
        n = len(next(iter(self.actions.values())))
        idx = []
        for _ in range(size):
            idx.append(np.minimum(np.arange(self.t, self.t + self.horizon), n - 1))
            self.t += self.horizon
        return {f"action.{p}": np.stack([a[i] for i in idx]) for p, a in self.actions.items()}
