# Serve cfg.policy over GR00T's policy-server protocol (ZMQ REQ/REP, msgpack, np.save arrays) on cfg.server until a
# client calls the `kill` endpoint (gala_exp.tasks.serve.serve_task; gala_exp.policies.server).
_target_: gala_exp.tasks.serve.serve_task
_partial_: true
