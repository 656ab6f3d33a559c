# @package source
# HOI4D (Table VIII: 891,600 frames, human hands): its colour videos and its MANO hand annotations, posed with your
# licensed MANO files, into ${output} — the root data=gala_mixture reads for `hoi4d` (gala_exp.prepare.hoi4d).
#   GALA_HOI4D_RELEASE=/data/HOI4D GALA_MANO_DIR=~/mano python run.py experiment=prepare source=hoi4d
name: hoi4d
env_var: GALA_HOI4D_RELEASE
release: ${oc.env:GALA_HOI4D_RELEASE,${paths.data_dir}/releases/hoi4d}   # holds HOI4D_release/, Hand_pose/, camera_params/
output: ${oc.env:GALA_HOI4D_ROOT,${paths.data_dir}/hoi4d}
work: ${paths.data_dir}/prepare/hoi4d      # per-episode work folders (resume) and manifest.json
converter:
  _target_: gala_exp.prepare.hoi4d.HOI4D
  _recursive_: false       # the reconstructor below is built by each worker from its config, not here
  mano_dir: ${oc.env:GALA_MANO_DIR,null}   # MANO_RIGHT.pkl + MANO_LEFT.pkl (licensed: mano.is.tue.mpg.de)
  fps: 15.0                # HOI4D's videos; a sequence at another rate fails, named
  image_size: [240, 426]   # *reading*: stored at 240 px high (16:9 kept); the DataModule resizes to 224 x 224
  flat_hand_mean: true     # *reading*: HOI4D's poses are full axis-angle without MANO's mean pose (checked by
                           # reprojection onto kps2D on every episode)
  max_reprojection_px: 20.0
  video_codec: h264
  crf: null
  gop: 2
  hands: annotations       # where the hands come from: the release's annotations, or `video`: the reconstructor below
                           # run on the decoded frames (App. A-a's route), the annotations then the episode's check
  reconstructor: null      # hands=video's (gala_exp.hands); null: MediaPipe's landmarks + the procedural hand (the
                           # embedded default, in .venv-hands); WiLoR from your own files: source.converter.reconstructor=
                           # '{_target_: gala_exp.hands.mesh_regressor.WiLoR, checkpoint: .., config: .., detector: ..,
                           # mano: ../MANO_RIGHT.pkl, device: cuda}'
  intrinsics_size: [1920, 1080]   # the frames HOI4D's intrinsics describe (its colour camera), scaled to image_size
