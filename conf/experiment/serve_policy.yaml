# @package _global_
# Serve a policy to any GR00T-protocol client (our evaluator, RoboCasa's client, GR00T's own) until `kill`.
# python run.py experiment=serve_policy                              -> random policy on tcp://127.0.0.1:5555
# python run.py experiment=serve_policy policy=constant server.port=5556 server.api_token=secret
defaults:
  - /policy: random          # random | constant | replay | vla (the scripted experts run in-process only)
  - override /task: serve
task_name: serve_policy
server:
  host: 127.0.0.1            # loopback only; 0.0.0.0 exposes the policy to the network (then set an api_token)
  port: 5555                 # GR00T's default; 0 = an ephemeral port (written to ready_file)
  api_token: null            # when set, every request must carry it
  max_message_bytes: 67108864  # 64 MiB: larger requests get an error reply, undecoded
  ready_file: null           # a path: written with the bound address once listening
  default_wire: main         # replies go out in each request's encoding (np.save: GR00T N1.5; msgpack-numpy: N1.6
                             # and main); this one only until a request has shown one (a first ping)
