"""The embedded mini corpus (`python run.py experiment=make_mini`, or `data=mini` on first use)::

    corpus.py          build_corpus, ensure_corpus, is_complete, the manifest (corpus.json), SCALES, CORPUS_VERSION
    sources/           one module per source (human, robotiq, gr1, inspire) on `sources/base.py`'s Source
    scenes.py          the MuJoCo scenes the sources render (robosuite models + the procedural hand)
    procedural_hand.py the capsule human hand: kinematics, keypoints, mesh, MJCF
    motions.py         minimum-jerk keyframe motions, closure postures, task programs
    gl.py              offscreen GL backend probing (EGL, OSMesa)
    contact_sheet.py   the labelled PNG of a few frames per source
"""
