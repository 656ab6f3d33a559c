"""The contracts below the simulator, the policies, the synthetic data and the evaluation (docs/design.md §5).

Standard library and numpy only, so each module also runs inside RoboCasa's own environment:

    gr1      the GR-1 layout: the 44-d state/action groups, the body parts, the released key order, arm joints
    gr00t    GR00T's observation/action keys and modality config, observation checks, batch helpers
    rollout  one closed-loop episode (the rollout step), the episode-seed rule, App. C's step limits
"""
