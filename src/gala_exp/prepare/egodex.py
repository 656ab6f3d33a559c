"""EgoDex -> a LeRobot v3.0 human-video dataset with the hand sidecar, from the release's ARKit hand joints.

The release's layout (EgoDex's README; `gala_exp.synth.releases.write_egodex_release` writes it for the tests)::

    <part>/<task>/<i>.mp4     1920 x 1080, 30 Hz egocentric video
    <part>/<task>/<i>.hdf5    camera/intrinsic (3, 3); transforms/<joint> (N, 4, 4) in ARKit's world frame, for
                              `camera` and every body joint — 25 per hand (leftHand, leftThumbKnuckle, ...,
                              leftLittleFingerTip); confidences/<joint> (N,); attrs llm_description (the task text)

One file pair is one episode. This is the *annotation route* (a labelled alternative to App. A-a's WiLoR on the
video; App. F keeps EgoDex's camera-based variant): each hand's joints are moved into the camera frame
(OpenCV axes: ARKit's camera has y up and z backwards, so p_cv = diag(1, -1, -1) T_camera⁻¹ p_world), mapped to the
21 OpenPose keypoints (*reading*: ARKit's knuckle = MCP, intermediate base = PIP, intermediate tip = DIP; for the
thumb knuckle = CMC, intermediate base = MCP, intermediate tip = IP; the finger metacarpals are dropped), and lifted
to a mesh by fitting the project's hand model to them (`hands.fit`: EgoDex has no MANO). A hand is valid in a frame
when the mean confidence of its 21 joints reaches `min_confidence` (*reading*: 0.5); the confidences weigh the fit.

Checks: the valid keypoints must lie in front of the camera and mostly inside its image (a wrong camera convention
puts them behind it: the episode fails with the fraction); the fit's RMS residual per hand is recorded (median,
max, mm).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gala_exp.lerobot.video import iter_frames, probe_video
from gala_exp.prepare.units import ConversionError, Unit, video_features
from gala_exp.prepare.video_hands import VideoHands

__all__ = ["CAMERA", "OPENPOSE_FROM_ARKIT", "EgoDex"]

CAMERA = "observation.images.ego_view"
#: the ARKit joint (without its side prefix) of each of the 21 OpenPose keypoints
OPENPOSE_FROM_ARKIT: tuple[str, ...] = (
    ("Hand", "ThumbKnuckle", "ThumbIntermediateBase", "ThumbIntermediateTip", "ThumbTip")
    + tuple(f"{f}Finger{j}" for f in ("Index", "Middle", "Ring", "Little")
            for j in ("Knuckle", "IntermediateBase", "IntermediateTip", "Tip"))
)
_ARKIT_CV = np.diag([1.0, -1.0, -1.0])
_SIDES = ("left", "right")


class EgoDex:
    """The EgoDex converter (module docstring)."""

    name = "egodex"
    embodiment = "human_hand"
    cameras = (CAMERA,)

    def __init__(self, *, fps: float = 30.0, image_size=(240, 426), min_confidence: float = 0.5,
                 min_in_front: float = 0.9, fit_iterations: int = 15, video_codec: str = "h264",
                 crf: int | None = None, gop: int = 2, hands: str = "annotations", reconstructor=None,
                 intrinsics_size=(1920, 1080)):
        self.fps = float(fps)
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.min_confidence = float(min_confidence)
        self.min_in_front = float(min_in_front)
        self.fit_iterations = int(fit_iterations)
        self.video_codec, self.crf, self.gop = video_codec, crf, int(gop)
        # the ARKit joints fitted, or a reconstructor on the video
        self.route = VideoHands(hands, reconstructor, intrinsics_size)
        self._hands = None

    def settings(self) -> dict:
        return {"fps": self.fps, "image_size": list(self.image_size), "min_confidence": self.min_confidence,
                "min_in_front": self.min_in_front, "fit_iterations": self.fit_iterations,
                "video_codec": self.video_codec, "crf": self.crf, "gop": self.gop, "hand_model": "procedural_hand",
                **self.route.settings()}

    def features(self) -> dict:
        return video_features(CAMERA, self.image_size)

    def sidecar(self) -> dict:
        if self.route.video:
            return self.route.sidecar("EgoDex")
        return {"topology": "procedural_hand", "frame": "camera",
                "source": "EgoDex's ARKit hand joints, the project's hand model fitted to them (gala_exp.hands.fit)"}

    def _models(self):
        if self._hands is None:
            from gala_exp.embodiments.procedural_hand import ProceduralHand

            self._hands = {s: ProceduralHand(s) for s in _SIDES}
        return self._hands

    def faces(self) -> np.ndarray:
        if self.route.video:
            return self.route.reconstructor().faces()
        return self._models()["right"].faces.copy()

    def discover(self, root: str | Path) -> list[Unit]:
        root = Path(root)
        files = sorted(root.glob("**/*.hdf5"))
        if not files:
            raise FileNotFoundError(f"{root}: no EgoDex episode (<part>/<task>/<i>.hdf5 beside <i>.mp4) below it")
        units = []
        for h5 in files:
            rel = h5.relative_to(root).with_suffix("")
            mp4 = h5.with_suffix(".mp4")
            inputs = [str(h5.relative_to(root))] + ([str(mp4.relative_to(root))] if mp4.is_file() else [])
            units.append(Unit(id=str(rel), root=str(root), files=tuple(inputs),
                              task=h5.parent.name.replace("_", " "),
                              meta={"hdf5": inputs[0], "video": str(mp4.relative_to(root))}))
        return units

    # -------------------------------------------------------------------------------------------- conversion
    def _read(self, path: Path) -> dict:
        import h5py

        try:
            with h5py.File(path, "r") as f:
                tf, conf = f["transforms"], f["confidences"]
                out = {"intrinsic": np.asarray(f["camera/intrinsic"], dtype=np.float64),
                       "camera": np.asarray(tf["camera"], dtype=np.float64)}
                for side in _SIDES:
                    out[side] = np.stack([np.asarray(tf[side + j], dtype=np.float64)[:, :3, 3]
                                          for j in OPENPOSE_FROM_ARKIT], axis=1)
                    out[side + "_conf"] = np.stack([np.asarray(conf[side + j], dtype=np.float64)
                                                    for j in OPENPOSE_FROM_ARKIT], axis=1)
                desc = f.attrs.get("llm_description", f.attrs.get("description"))
                out["task"] = None if desc is None else (desc.decode() if isinstance(desc, bytes) else str(desc))
        except KeyError as e:
            raise ConversionError(f"{path}: an EgoDex field is missing ({e}); expected camera/intrinsic, "
                                  "transforms/<joint>, confidences/<joint>") from e
        except OSError as e:
            raise ConversionError(f"{path}: unreadable HDF5 file ({e})") from e
        return out

    def convert(self, unit: Unit, folder: Path) -> dict:
        from gala_exp.hands.fit import fit_hand
        from gala_exp.lerobot.writer import encode_episode_video

        root = Path(unit.root)
        video = root / unit.meta["video"]
        if not video.is_file():
            raise ConversionError(f"{root / unit.meta['hdf5']}: its video {video.name} is missing",
                                  bad_file=unit.meta["video"])
        try:
            info = probe_video(video)
            frames = np.stack([f for f, _ in iter_frames(video, self.image_size)])
        except ValueError as e:
            raise ConversionError(str(e), bad_file=unit.meta["video"]) from e
        if info["fps"] is None or abs(info["fps"] - self.fps) > 1e-3 * self.fps:
            raise ConversionError(f"{video}: {info['fps']} fps, the dataset is written at {self.fps:g}",
                                  bad_file=unit.meta["video"])
        try:
            d = self._read(root / unit.meta["hdf5"])
        except ConversionError as e:
            e.bad_file = unit.meta["hdf5"]
            raise
        n = len(frames)
        m = len(d["camera"])
        if m < n:
            raise ConversionError(f"{unit.meta['hdf5']}: {m} pose frames for {n} video frames",
                                  bad_file=unit.meta["hdf5"])
        cam = d["camera"][:n]
        inv_r = np.transpose(cam[:, :3, :3], (0, 2, 1))
        video_route = self.route.video
        if video_route:
            rec = self.route(frames, d["intrinsic"])
            verts, kps, valid = rec["vertices"], rec["keypoints"].astype(np.float32), rec["valid"]
            ann_kps, ann_ok = np.zeros((n, 2, 21, 3)), np.zeros((n, 2), dtype=bool)
        else:
            hand_model = self._models()
            nv = hand_model["right"].num_vertices
            verts = np.zeros((n, 2, nv, 3), dtype=np.float32)
            kps = np.zeros((n, 2, 21, 3), dtype=np.float32)
            valid = np.zeros((n, 2), dtype=bool)
        checks = {"frames": n, "pose_frames": m}
        in_front, inside, resid = [], [], []
        for s, side in enumerate(_SIDES):
            world, conf = d[side][:n], d[side + "_conf"][:n]
            local = np.einsum("tij,tkj->tki", inv_r, world - cam[:, None, :3, 3])  # ARKit camera axes
            kp = local @ _ARKIT_CV  # OpenCV camera axes
            ok = (conf.mean(1) >= self.min_confidence) & np.isfinite(kp).all((1, 2))
            if not ok.any():
                continue
            if video_route:  # the annotation is the check
                ann_kps[ok, s], ann_ok[:, s] = kp[ok], ok
            in_front.append(kp[ok, :, 2].ravel() > 0.05)
            uv = kp[ok] @ d["intrinsic"].T
            z = np.where(uv[..., 2:] > 1e-6, uv[..., 2:], np.inf)
            uv = uv[..., :2] / z
            w_img, h_img = 2 * d["intrinsic"][0, 2], 2 * d["intrinsic"][1, 2]
            inside.append(((uv[..., 0] >= 0) & (uv[..., 0] < w_img) & (uv[..., 1] >= 0) & (uv[..., 1] < h_img)).ravel())
            if video_route:
                continue
            fit = fit_hand(np.where(ok[:, None, None], kp, np.nan), side, weights=conf, hand=hand_model[side],
                           max_iter=self.fit_iterations)
            good = fit.valid
            verts[good, s], kps[good, s], valid[good, s] = fit.vertices[good], fit.keypoints[good], True
            resid.append(fit.residual[good])
            checks[f"{side}_scale"] = fit.scale
        checks["valid_hands"] = int(valid.sum())
        if in_front:
            front = float(np.concatenate(in_front).mean())
            checks.update({"in_front_of_camera": front, "inside_image": float(np.concatenate(inside).mean())})
            if front < self.min_in_front:
                raise ConversionError(f"{unit.id}: only {front:.0%} of the hands' keypoints lie in front of the "
                                      "camera: the camera transform or its axis convention does not match the release",
                                      bad_file=unit.meta["hdf5"])
            if resid:
                r = np.concatenate(resid) * 1000
                checks.update({"fit_residual_mm_median": float(np.median(r)), "fit_residual_mm_max": float(r.max())})
        if video_route:
            checks.update({**rec["checks"], **self.route.compare(rec, ann_kps, ann_ok)})
        enc = encode_episode_video(folder / "video-ego_view.mp4", frames, self.fps, codec=self.video_codec,
                                   crf=self.crf, gop=self.gop)
        np.savez(folder / "hands.npz", vertices=verts, keypoints=kps, valid=valid)
        return {"frames": n, "checks": checks, "files": {"hands": "hands.npz"}, "videos": {CAMERA: enc},
                "task": d["task"] or unit.task}
