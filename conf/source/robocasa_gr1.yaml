# @package source
# RoboCasa-GR1 (Table VIII: 5,820,277 frames, GR-1 with Fourier hands): GR00T's v2.0 releases, one dataset per task
# (gr1_unified.<Task>/...), checked and merged into one dataset with GR00T's modality.json carried over
# (gala_exp.prepare.lerobot_port):
#   GALA_ROBOCASA_GR1_RELEASE=/data/robocasa_gr1 python run.py experiment=prepare source=robocasa_gr1
name: robocasa_gr1
env_var: GALA_ROBOCASA_GR1_RELEASE
release: ${oc.env:GALA_ROBOCASA_GR1_RELEASE,${paths.data_dir}/releases/robocasa_gr1}
output: ${oc.env:GALA_ROBOCASA_GR1_ROOT,${paths.data_dir}/robocasa_gr1}
work: ${paths.data_dir}/prepare/robocasa_gr1
converter:
  _target_: gala_exp.prepare.lerobot_port.LeRobotPort
  name: robocasa_gr1
  cameras: [observation.images.ego_view]
  state_key: observation.state     # 44-d, GR00T's modality.json groups (left_arm, right_arm, hands, waist, ...)
  action_key: action
  keep: []
  expect:
    versions: [v2.0, v2.1]
    fps: 20
    state_dim: 44
    action_dim: 44
    state_names: null
  video_codec: null
  crf: null
  gop: 2
