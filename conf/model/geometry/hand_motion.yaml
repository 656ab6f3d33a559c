# METIS-style hand motion: per-hand wrist/MCP/fingertip keypoint streams with a keypoint decoder.
_target_: gala_exp.models.latent_action.geometry_variants.HandMotionGeometry  # hand_motion
_partial_: true               # the module supplies the sizes
hidden: 256                   # keypoint decoder width
# Reading: "start" = both frames' keypoints in the START frame's wrist frame (batch keypoints_in_start), so
# the goal's wrist slot is the wrist displacement R_start^T (p_goal - p_start) and the fingertips carry the wrist
# motion. Wrist pose from the state (inspire, xhand 21-d), the arm's FK (gr1_fourier, panda_gripper, robotiq_2f85) or
# the sidecar's palm frame (human_hand); unknown (xhand 12-/18-d): own-frame goal, its wrist slot masked.
# "own" = each frame in its own wrist frame (wrist slot always zero: wrist motion invisible; the earlier reading).
keypoint_frame: start
