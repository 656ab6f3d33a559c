# The embedded suite's scripted expert (gala_exp.envs.experts.ScriptedExpert): privileged simulator state + IK
# over waist and arm. It reads the simulator through bind_env, so it runs in-process only (evaluator=sim_mini,
# whose run_episode binds it), never behind the policy server. The positive control of the embedded suite.
_target_: gala_exp.envs.experts.ScriptedExpert
horizon: 16                # actions per chunk (App. C: 16, executed whole)
max_retries: 2             # re-grasps after a lift that left the can behind
