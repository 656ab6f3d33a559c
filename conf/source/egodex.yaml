# @package source
# EgoDex (Table VIII: 15,649,158 frames, human hands): its videos and its ARKit hand joints, lifted to meshes by
# fitting the project's hand model, into ${output} — the root data=gala_mixture reads for `egodex`
# (gala_exp.prepare.egodex). Point `release` at the unzipped parts (part1/ ... part5/, test/, extra/):
#   GALA_EGODEX_RELEASE=/data/egodex python run.py experiment=prepare source=egodex
name: egodex
env_var: GALA_EGODEX_RELEASE
release: ${oc.env:GALA_EGODEX_RELEASE,${paths.data_dir}/releases/egodex}
output: ${oc.env:GALA_EGODEX_ROOT,${paths.data_dir}/egodex}
work: ${paths.data_dir}/prepare/egodex
converter:
  _target_: gala_exp.prepare.egodex.EgoDex
  _recursive_: false       # the reconstructor below is built by each worker from its config, not here
  fps: 30.0                # EgoDex's 30 Hz
  image_size: [240, 426]   # *reading*: stored at 240 px high (16:9 kept); the DataModule resizes to 224 x 224
  min_confidence: 0.5      # *reading*: a hand is valid where its 21 joints' mean ARKit confidence reaches this
  min_in_front: 0.9        # an episode whose valid keypoints are not in front of the camera fails (convention)
  fit_iterations: 15       # Levenberg-Marquardt iterations of the keypoint -> mesh fit (gala_exp.hands.fit)
  video_codec: h264
  crf: null
  gop: 2
  hands: annotations       # where the hands come from: the release's annotations, or `video`: the reconstructor below
                           # run on the decoded frames (App. A-a's route), the annotations then the episode's check
  reconstructor: null      # hands=video's (gala_exp.hands); null: MediaPipe's landmarks + the procedural hand (the
                           # embedded default, in .venv-hands); WiLoR from your own files: source.converter.reconstructor=
                           # '{_target_: gala_exp.hands.mesh_regressor.WiLoR, checkpoint: .., config: .., detector: ..,
                           # mano: ../MANO_RIGHT.pkl, device: cuda}'
  intrinsics_size: [1920, 1080]   # the frames EgoDex's intrinsics describe (its colour camera), scaled to image_size
