# Replay recorded action sequences chunk by chunk from each episode's start (an .npz with `action.<part>` arrays of
# shape (T, d), e.g. a demonstration's actions): `policy.actions=/path/to/actions.npz`.
_target_: gala_exp.policies.base.ReplayPolicy
actions: ???
