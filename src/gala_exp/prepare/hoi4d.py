"""HOI4D -> a LeRobot v3.0 human-video dataset with the hand sidecar, from the release's own MANO annotations.

The release's layout (HOI4D's README; `gala_exp.synth.releases.write_hoi4d_release` writes it for the tests)::

    HOI4D_release/<subject>/<H>/<C>/<N>/<S>/<s>/<T>/align_rgb/image.mp4      the colour video (1920 x 1080)
    Hand_pose/handpose_right_hand/<subject>/<H>/.../<T>/<frame>.pickle      per annotated frame:
    Hand_pose/handpose_left_hand/...                                           poseCoeff (48: 3 global + 45
                                                                               axis-angle), beta (10), trans (3),
                                                                               kps2D (21 x 2, pixels)
    camera_params/<subject>/intrin.npy                                         3 x 3 intrinsics

One sequence is one episode. Its hands are posed with the user's MANO files (`hands.mano.ManoModel`, licensed: never
downloaded) in the camera frame. This is the *annotation route*, a labelled alternative to App. A-a's: the paper
reconstructs every human frame with WiLoR from the video (App. F keeps the camera-based variant of HOI4D); the
release's own poses are what WiLoR's would be compared with.

Checks that catch a wrong reading of the release instead of writing wrong hands: every annotated hand's 21
keypoints are projected with the intrinsics and compared with its ``kps2D``; a median error above
``max_reprojection_px`` fails the episode with the number (wrong MANO files, ``flat_hand_mean``, units or frame).
The keypoint order of ``kps2D`` (OpenPose or MANO's native) is taken as the one that projects closer, and recorded.
A corrupt or malformed annotation file makes that hand invalid in that frame and is listed by name; a corrupt
video fails its episode, named. Frames without an annotation file keep their image with the hand marked invalid.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from gala_exp.geometry.hand import MANO_TO_OPENPOSE
from gala_exp.lerobot.video import iter_frames, probe_video
from gala_exp.prepare.units import ConversionError, Unit, video_features
from gala_exp.prepare.video_hands import VideoHands

__all__ = ["CAMERA", "HOI4D"]

CAMERA = "observation.images.ego_view"
_SIDES = ("left", "right")  # the sidecar's hand axis: 0 = left, 1 = right
_INVERSE = np.argsort(MANO_TO_OPENPOSE)  # OpenPose order -> MANO's native order


class HOI4D:
    """The HOI4D converter (module docstring). `mano_dir` holds MANO_RIGHT.pkl and MANO_LEFT.pkl."""

    name = "hoi4d"
    embodiment = "human_hand"
    cameras = (CAMERA,)

    def __init__(self, mano_dir: str | None = None, *, fps: float = 15.0, image_size=(240, 426),
                 flat_hand_mean: bool = True, max_reprojection_px: float = 20.0, video_codec: str = "h264",
                 crf: int | None = None, gop: int = 2, hands: str = "annotations", reconstructor=None,
                 intrinsics_size=(1920, 1080)):
        self.mano_dir = None if mano_dir is None else str(Path(mano_dir).expanduser())
        self.fps = float(fps)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.flat_hand_mean = bool(flat_hand_mean)
        self.max_reprojection_px = float(max_reprojection_px)
        self.video_codec, self.crf, self.gop = video_codec, crf, int(gop)
        # the MANO annotations posed, or a reconstructor on the video
        self.route = VideoHands(hands, reconstructor, intrinsics_size)
        self._mano = None

    # -------------------------------------------------------------------------------------------- description
    def settings(self) -> dict:
        """Everything that changes the output: part of every unit's digest."""
        files = {}
        if self.mano_dir is not None:
            for side in ("RIGHT", "LEFT"):
                p = Path(self.mano_dir) / f"MANO_{side}.pkl"
                files[side] = [p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else None
        return {"fps": self.fps, "image_size": list(self.image_size), "flat_hand_mean": self.flat_hand_mean,
                "max_reprojection_px": self.max_reprojection_px, "video_codec": self.video_codec, "crf": self.crf,
                "gop": self.gop, "mano": files, **self.route.settings()}

    def features(self) -> dict:
        return video_features(CAMERA, self.image_size)

    def sidecar(self) -> dict:
        if self.route.video:
            return self.route.sidecar("HOI4D")
        return {"topology": "mano", "frame": "camera",
                "source": "HOI4D's MANO annotations (poseCoeff, beta, trans) posed with the user's MANO files"}

    def faces(self) -> np.ndarray:
        if self.route.video:
            return self.route.reconstructor().faces()
        return self._models()["right"].faces.numpy()

    # -------------------------------------------------------------------------------------------- discovery
    def discover(self, root: str | Path) -> list[Unit]:
        root = Path(root)
        release = root / "HOI4D_release"
        if not release.is_dir():
            raise FileNotFoundError(f"{root} is not a HOI4D release: no HOI4D_release/ folder (expected "
                                    "HOI4D_release/<subject>/<H>/<C>/<N>/<S>/<s>/<T>/align_rgb/image.mp4)")
        units = []
        for video in sorted(release.glob("**/align_rgb/image.mp4")):
            rel = video.parent.parent.relative_to(release)
            parts = rel.parts
            if len(parts) != 7:
                continue  # not a sequence folder of the documented depth
            files = [str(video.relative_to(root))]
            for side in _SIDES:
                d = root / "Hand_pose" / f"handpose_{side}_hand" / rel
                if d.is_dir():
                    files += [str(p.relative_to(root)) for p in sorted(d.glob("*.pickle"))]
            intrin = root / "camera_params" / parts[0] / "intrin.npy"
            if intrin.is_file():
                files.append(str(intrin.relative_to(root)))
            c, n, t = parts[2], parts[3], parts[6]  # <subject>/<H>/<C>/<N>/<S>/<s>/<T>
            units.append(Unit(id=str(rel), root=str(root), files=tuple(files),
                              task=f"HOI4D category {c}, object {n}, task {t}",
                              meta={"intrinsics": str(intrin.relative_to(root)), "video": files[0]}))
        if not units:
            raise FileNotFoundError(f"{release}: no sequence (no <7 levels>/align_rgb/image.mp4 below it)")
        return units

    # -------------------------------------------------------------------------------------------- conversion
    def _models(self) -> dict:
        if self._mano is None:
            from gala_exp.hands.mano import ManoModel

            if self.mano_dir is None:
                raise ValueError("HOI4D's hands need the MANO model files: set prepare.converter.mano_dir to the "
                                 "folder holding your licensed MANO_RIGHT.pkl and MANO_LEFT.pkl")
            self._mano = {s: ManoModel.load(Path(self.mano_dir) / f"MANO_{s.upper()}.pkl", side=s,
                                            flat_hand_mean=self.flat_hand_mean) for s in _SIDES}
        return self._mano

    def convert(self, unit: Unit, folder: Path) -> dict:
        """Convert one sequence into `folder`: {"frames", "checks", "files", "bad_files"} (ConversionError when the
        whole episode cannot be had)."""
        import torch

        from gala_exp.lerobot.writer import encode_episode_video

        root = Path(unit.root)
        video = root / unit.meta["video"]
        try:
            info = probe_video(video)
        except ValueError as e:
            raise ConversionError(str(e), bad_file=unit.meta["video"]) from e
        if info["fps"] is None or abs(info["fps"] - self.fps) > 1e-3 * self.fps:
            raise ConversionError(f"{video}: {info['fps']} fps, the dataset is written at {self.fps:g} (set "
                                  "prepare.converter.fps, or convert such sequences separately)",
                                  bad_file=unit.meta["video"])
        try:
            frames = np.stack([f for f, _ in iter_frames(video, self.image_size)])
        except ValueError as e:
            raise ConversionError(str(e), bad_file=unit.meta["video"]) from e
        n = len(frames)
        intrin_path = root / unit.meta["intrinsics"]
        if not intrin_path.is_file():
            raise ConversionError(f"{intrin_path}: the subject's camera intrinsics are missing",
                                  bad_file=unit.meta["intrinsics"])
        k = np.load(intrin_path)
        if k.shape != (3, 3) or not np.isfinite(k).all():
            raise ConversionError(f"{intrin_path}: intrinsics must be a finite 3 x 3 matrix, got {k.shape}",
                                  bad_file=unit.meta["intrinsics"])

        # the annotation route's hands; on the video route the same, as its check, where the MANO files are given
        annotated = not self.route.video or self.mano_dir is not None
        models = self._models() if annotated else None
        nv = models["right"].num_vertices if annotated else 0
        verts = np.zeros((n, 2, nv, 3), dtype=np.float32)
        kps = np.zeros((n, 2, 21, 3), dtype=np.float32)
        valid = np.zeros((n, 2), dtype=bool)
        bad, beyond, err_op, err_native = [], 0, [], []
        for s, side in enumerate(_SIDES if annotated else ()):
            prefix = f"Hand_pose/handpose_{side}_hand/{unit.id}/"
            rows, params = [], []
            for rel in unit.files:
                if not rel.startswith(prefix):
                    continue
                stem = Path(rel).stem
                try:
                    f = int(stem)
                except ValueError:
                    bad.append({"file": rel, "error": "not a frame-numbered pickle"})
                    continue
                if f >= n:
                    beyond += 1
                    continue
                try:
                    params.append(_read_pose(root / rel))
                    rows.append(f)
                except ValueError as e:
                    bad.append({"file": rel, "error": str(e)})
            if not rows:
                continue
            p = {key: torch.as_tensor(np.stack([q[key] for q in params]), dtype=torch.float64)
                 for key in params[0]}
            out = models[side](p["poseCoeff"][:, :3], p["poseCoeff"][:, 3:], p["beta"], p["trans"])
            rows = np.asarray(rows)
            verts[rows, s] = out["vertices"].numpy()
            kp = out["keypoints"].numpy()
            kps[rows, s] = kp
            valid[rows, s] = True
            uv = kp @ k.T
            uv = uv[..., :2] / np.where(np.abs(uv[..., 2:]) < 1e-9, 1e-9, uv[..., 2:])
            given = p["kps2D"].numpy()
            err_op.append(np.linalg.norm(uv - given, axis=-1).ravel())
            err_native.append(np.linalg.norm(uv[:, _INVERSE] - given, axis=-1).ravel())
        checks = {"annotated_hands": int(valid.sum()), "frames": n, "pickles_beyond_video": beyond}
        if err_op:
            e_op, e_nat = np.median(np.concatenate(err_op)), np.median(np.concatenate(err_native))
            order, err = ("openpose", e_op) if e_op <= e_nat else ("mano", e_nat)
            checks.update({"kps2D_order": order, "reprojection_px_median": float(err)})
            if err > self.max_reprojection_px:
                raise ConversionError(
                    f"{unit.id}: the posed hands do not project onto HOI4D's kps2D (median {err:.1f} px > "
                    f"{self.max_reprojection_px:g}): the MANO files, flat_hand_mean={self.flat_hand_mean}, the "
                    f"units or the frame do not match this release")
        if self.route.video:
            rec = self.route(frames, k)
            checks.update(rec["checks"])
            if annotated:
                checks.update(self.route.compare(rec, kps, valid))
            verts, kps, valid = rec["vertices"], rec["keypoints"].astype(np.float32), rec["valid"]
        enc = encode_episode_video(folder / "video-ego_view.mp4", frames, self.fps, codec=self.video_codec,
                                   crf=self.crf, gop=self.gop)
        np.savez(folder / "hands.npz", vertices=verts, keypoints=kps, valid=valid)
        return {"frames": n, "checks": checks, "bad_files": bad, "files": {"hands": "hands.npz"},
                "videos": {CAMERA: enc}}


def _read_pose(path: Path) -> dict:
    """One HOI4D hand-pose pickle -> float64 arrays, checked (ValueError naming what is wrong)."""
    try:
        with open(path, "rb") as fh:
            d = pickle.load(fh, encoding="latin1")
    except Exception as e:  # a truncated or foreign file: any unpickling error
        raise ValueError(f"unreadable pickle ({type(e).__name__}: {e})") from e
    if not isinstance(d, dict):
        raise ValueError(f"a dict expected, got {type(d).__name__}")
    want = {"poseCoeff": (48,), "beta": (10,), "trans": (3,), "kps2D": (21, 2)}
    out = {}
    for key, shape in want.items():
        if key not in d:
            raise ValueError(f"field {key!r} missing (has {sorted(d)})")
        a = np.asarray(d[key], dtype=np.float64)
        if a.size != int(np.prod(shape)):
            raise ValueError(f"field {key!r} must hold {shape}, got {a.shape}")
        a = a.reshape(shape)
        if not np.isfinite(a).all():
            raise ValueError(f"field {key!r} holds non-finite values")
        out[key] = a
    return out
