# @package source
# DROID (Table VIII: 27,044,326 frames, Franka + Robotiq 2F-85) from a LeRobot port (cadene/droid_1.0.1 v2.1,
# lerobot/droid_1.0.1 v3.0), checked against the schema the robotiq_2f85 embodiment needs and rewritten with only
# the two cameras, the state and the action training reads (gala_exp.prepare.lerobot_port):
#   huggingface-cli download lerobot/droid_1.0.1 --repo-type dataset --local-dir /data/droid_port   (yourself)
#   GALA_DROID_RELEASE=/data/droid_port python run.py experiment=prepare source=droid
name: droid
env_var: GALA_DROID_RELEASE
release: ${oc.env:GALA_DROID_RELEASE,${paths.data_dir}/releases/droid}
output: ${oc.env:GALA_DROID_ROOT,${paths.data_dir}/droid}
work: ${paths.data_dir}/prepare/droid
converter:
  _target_: gala_exp.prepare.lerobot_port.LeRobotPort
  name: droid
  cameras: [observation.images.exterior_1_left, observation.images.wrist_left]   # data=gala_mixture's two views
  state_key: observation.state     # 7 joint positions + the gripper position (the port's LeRobot standard)
  action_key: action               # the same layout, targets
  keep: []
  expect:
    versions: [v2.1, v3.0]
    fps: 15
    state_dim: 8
    action_dim: 8
    state_names: null              # the ports name the gripper "gripper" or "gripper_position": not checked
  video_codec: null                # null: the port's own codec (its v2.1 episode files are copied, not re-encoded)
  crf: null
  gop: 2
