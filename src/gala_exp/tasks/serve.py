"""The `serve` task: serve ``cfg.policy`` over GR00T's policy-server protocol until a client calls ``kill``.

``python run.py experiment=serve_policy [policy=random|constant|replay] [server.port=5555]`` (settings:
``conf/experiment/serve_policy.yaml``; protocol: :mod:`gala_exp.policies.server`). Returns the request and error
counts, which ``metrics.json`` records when the server stops.
"""

from __future__ import annotations

import logging

import hydra

from gala_exp.policies.server import serve

log = logging.getLogger(__name__)

__all__ = ["serve_task"]


def serve_task(cfg) -> dict:
    """Instantiate ``cfg.policy`` and serve it on ``cfg.server`` (host, port, api_token, max_message_bytes)."""
    policy = hydra.utils.instantiate(cfg.policy)
    if callable(policy) and not hasattr(policy, "get_action"):  # a policy factory (e.g. policy=vla): build it here
        policy = policy()
    if hasattr(policy, "bind_env"):
        raise ValueError(f"{type(policy).__name__} reads the simulator's own state (bind_env), so it runs in-process "
                         "only and cannot be served: evaluate it with `python run.py experiment=eval "
                         "evaluator=sim_mini policy=scripted`")
    s = cfg.server
    stats = serve(policy, host=str(s.host), port=int(s.port), api_token=s.get("api_token"),
                  max_message_bytes=int(s.max_message_bytes), ready_file=s.get("ready_file"),
                  default_wire=str(s.get("default_wire") or "main"))
    log.info("policy server stopped after %d requests (%d errors)", stats["requests"], stats["errors"])
    return stats
