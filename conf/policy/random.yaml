# Uniform random absolute joint targets within the GR-1 joint limits, drawn afresh per step and per episode seed:
# App. C's near-zero control. Radians. Arms and waist: robosuite's gr1/robot.xml ranges (shoulder pitch, roll, yaw,
# elbow, wrist yaw, roll, pitch; waist yaw, pitch, roll). Hands: the 6 actuated Fourier-hand joints, [0, 1.5]
# (fourier_*_hand.xml: 0..1.22-1.74 by joint; one range for all is our simplification).
_target_: gala_exp.policies.base.RandomPolicy
seed: ${seed}
joint_limits:
  left_arm: [[-3.0, 0.0, -3.0, -3.0, -3.0, -1.5, -1.5], [3.0, 3.0, 3.0, 0.0, 3.0, 1.5, 1.5]]
  right_arm: [[-3.0, -3.0, -3.0, -3.0, -3.0, -1.5, -1.5], [3.0, 0.0, 3.0, 0.0, 3.0, 1.5, 1.5]]
  left_hand: [0.0, 1.5]
  right_hand: [0.0, 1.5]
  waist: [[-1.05, -0.52, -0.7], [1.05, 1.22, 0.7]]
