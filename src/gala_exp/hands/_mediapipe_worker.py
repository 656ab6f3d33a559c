"""MediaPipe's hand landmarker over a stack of frames, run by `gala_exp.hands.landmarks` in its own environment.

    <hands python> _mediapipe_worker.py FRAMES.npy OUT.npz [--min-detection 0.3] [--complexity 1] [--video]

This file runs in the environment that has ``mediapipe==0.10.14`` (its wheel ships the palm-detection and
hand-landmark models, so nothing is downloaded; `scripts/env.sh` makes it as ``.venv-hands``), not the project's:
it imports numpy and mediapipe only. FRAMES.npy: (T, H, W, 3) uint8 RGB. OUT.npz, per frame and hand slot (0 left,
1 right, the person's own hands):

    image     (T, 2, 21, 3) float32  MediaPipe's image landmarks: x, y in pixels, z its relative depth (scaled as x)
    world     (T, 2, 21, 3) float32  its metric landmarks, metres, origin at the hand's approximate centre
    score     (T, 2) float32         the handedness score of the hand in the slot (0 where none)
    detected  (T, 2) bool

MediaPipe labels handedness for a mirrored (selfie) image; a camera that looks at the hands does not mirror, so each
frame is flipped left-right before the landmarker and the landmarks flipped back: its "Left" is then the person's
left hand. Two detections of one side keep the higher-scoring one.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("frames")
    p.add_argument("out")
    p.add_argument("--min-detection", type=float, default=0.3)
    p.add_argument("--complexity", type=int, default=1)
    p.add_argument("--video", action="store_true", help="track across frames (MediaPipe's video mode)")
    args = p.parse_args(argv)

    import mediapipe as mp

    frames = np.load(args.frames)
    if frames.ndim != 4 or frames.shape[-1] != 3 or frames.dtype != np.uint8:
        print(f"frames must be (T, H, W, 3) uint8, got {frames.dtype} {frames.shape}", file=sys.stderr)
        return 2
    T, H, W, _ = frames.shape
    image = np.zeros((T, 2, 21, 3), np.float32)
    world = np.zeros((T, 2, 21, 3), np.float32)
    score = np.zeros((T, 2), np.float32)
    detected = np.zeros((T, 2), bool)
    with mp.solutions.hands.Hands(static_image_mode=not args.video, max_num_hands=2,
                                  model_complexity=args.complexity,
                                  min_detection_confidence=args.min_detection) as hands:
        for t in range(T):
            result = hands.process(np.ascontiguousarray(frames[t, :, ::-1]))  # mirrored: see the docstring
            for lm, wl, hd in zip(result.multi_hand_landmarks or [], result.multi_hand_world_landmarks or [],
                                  result.multi_handedness or []):
                c = hd.classification[0]
                slot = 0 if c.label == "Left" else 1
                if detected[t, slot] and score[t, slot] >= c.score:
                    continue
                pts = np.array([[q.x, q.y, q.z] for q in lm.landmark], np.float64)
                image[t, slot, :, 0] = (1.0 - pts[:, 0]) * W  # flipped back to the camera's image
                image[t, slot, :, 1] = pts[:, 1] * H
                image[t, slot, :, 2] = pts[:, 2] * W
                w = np.array([[q.x, q.y, q.z] for q in wl.landmark], np.float64)
                w[:, 0] = -w[:, 0]
                world[t, slot] = w
                score[t, slot] = c.score
                detected[t, slot] = True
    np.savez(args.out, image=image, world=world, score=score, detected=detected)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
