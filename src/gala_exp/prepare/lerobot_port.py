"""Releases that are LeRobot datasets already — DROID's LeRobot ports, RoboCasa-GR1 (GR00T's v2.0 layout, one
dataset per task) — checked against the schema the embodiment needs and merged into one LeRobot v3.0 dataset with
only the features training reads.

Why convert what the DataModule can read: a DataModule source is one dataset, and RoboCasa-GR1 ships 24 (one per
task); DROID's ports carry three cameras, strings, extrinsics and velocities of which stage 1 reads two cameras, the
8-d state and the 8-d action. Each episode keeps its bytes where it can: a v2.x episode's mp4 is copied (remuxed
into the v3.0 file, never re-encoded); a v3.0 source's episode is cut out of its shared file by decoding and
re-encoding it with the source's codec.

The schema check (`expect`) runs on every dataset found and fails its episodes with what differs — the version, the
fps, a camera, the state/action width or the joint names — before anything is written; GR00T's
``meta/modality.json`` is carried over (the state/action groups stage 2 selects), and must be the same in every
dataset merged.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from gala_exp.lerobot.format import INFO_PATH
from gala_exp.prepare.units import ConversionError, Unit

__all__ = ["LeRobotPort"]


class LeRobotPort:
    """Merge the LeRobot datasets found under a release root (module docstring).

    cameras: the video keys kept; state_key / action_key: the numeric features kept (with `keep`: more);
    expect: {"versions": [...], "fps": x, "state_dim": n, "action_dim": n, "state_names": [...] | null}."""

    embodiment = None

    def __init__(self, name: str, *, cameras, state_key: str = "observation.state", action_key: str = "action",
                 keep=(), expect: dict | None = None, video_codec: str | None = None, crf: int | None = None,
                 gop: int = 2):
        self.name = str(name)
        self.cameras = tuple(cameras)
        self.state_key, self.action_key = state_key, action_key
        self.keep = tuple(keep)
        self.expect = dict(expect or {})
        self.video_codec, self.crf, self.gop = video_codec, crf, int(gop)
        self._info: dict | None = None
        self._sources: dict = {}  # dataset root -> its opened LeRobotSource (per process)
        self._modality = None
        self.fps = None

    def settings(self) -> dict:
        return {"cameras": list(self.cameras), "state_key": self.state_key, "action_key": self.action_key,
                "keep": list(self.keep), "expect": self.expect, "video_codec": self.video_codec, "crf": self.crf,
                "gop": self.gop}

    # -------------------------------------------------------------------------------------------- schema
    def _problems(self, info: dict) -> list[str]:
        e, feats, out = self.expect, info.get("features", {}), []
        if e.get("versions") and info.get("codebase_version") not in e["versions"]:
            out.append(f"codebase_version {info.get('codebase_version')!r}, expected one of {e['versions']}")
        if e.get("fps") is not None and float(info.get("fps", -1)) != float(e["fps"]):
            out.append(f"fps {info.get('fps')}, expected {e['fps']}")
        for cam in self.cameras:
            if feats.get(cam, {}).get("dtype") != "video":
                out.append(f"camera {cam!r} missing (videos: {[k for k, f in feats.items() if f['dtype'] == 'video']})")
        for key, dim in ((self.state_key, e.get("state_dim")), (self.action_key, e.get("action_dim"))):
            f = feats.get(key)
            if f is None:
                out.append(f"feature {key!r} missing")
            elif dim is not None and list(f.get("shape", [])) != [int(dim)]:
                out.append(f"{key!r} has shape {f.get('shape')}, expected [{dim}]")
        names = e.get("state_names")
        if names is not None and self.state_key in feats:
            got = feats[self.state_key].get("names")
            got = got.get("axes", got.get("motors")) if isinstance(got, dict) else got
            if list(got or []) != list(names):
                out.append(f"{self.state_key!r} names {got}, expected {list(names)}")
        for key in self.keep:
            if key not in feats:
                out.append(f"feature {key!r} missing")
        return out

    def discover(self, root: str | Path) -> list[Unit]:
        root = Path(root)
        roots = sorted({p.parent.parent for p in root.glob(f"**/{INFO_PATH}")})
        if not roots:
            raise FileNotFoundError(f"{root}: no LeRobot dataset (no {INFO_PATH}) below it")
        units = []
        for ds_root in roots:
            rel = ds_root.relative_to(root)
            info_rel = str(ds_root.relative_to(root) / INFO_PATH)
            info = json.loads((ds_root / INFO_PATH).read_text())
            problems = self._problems(info)
            if problems:  # one unit per dataset, failing with the schema's differences (nothing is read further)
                units.append(Unit(id=str(rel), root=str(root), files=(info_rel,), task="",
                                  meta={"dataset": str(rel), "schema": problems}))
                continue
            src = self._open(ds_root)
            for ep in src.episodes:
                files = {info_rel, str(ep.data_path.relative_to(root))}
                files |= {str(v.path.relative_to(root)) for k, v in ep.videos.items() if k in self.cameras}
                units.append(Unit(id=f"{rel}/episode_{ep.episode_index:06d}", root=str(root), files=tuple(sorted(files)),
                                  task=ep.tasks[0] if ep.tasks else "",
                                  meta={"dataset": str(rel), "episode": ep.episode_index}))
            self._remember(ds_root, src)
        return units

    def _remember(self, ds_root: Path, src) -> None:
        """The first dataset's feature descriptions and modality are the merged dataset's; the others must agree."""
        if self._info is None:
            self._info = {k: src.features[k] for k in (*self.cameras, self.state_key, self.action_key, *self.keep)}
            self._video_info = {k: src.features[k].get("info", {}) for k in self.cameras}
            self._modality = src.modality
            self.fps = float(src.fps)
        elif src.modality != self._modality:
            raise ValueError(f"{ds_root}: meta/modality.json differs from the first dataset's: cannot merge them")
        elif float(src.fps) != self.fps:
            raise ValueError(f"{ds_root}: {src.fps} fps, the first dataset's is {self.fps}")

    def features(self) -> dict:
        out = {}
        for k, f in self._info.items():
            f = {kk: vv for kk, vv in f.items() if kk != "info"}
            out[k] = f
        return out

    def modality(self):
        return self._modality

    @property
    def writer_codec(self) -> str:
        if self.video_codec:
            return self.video_codec
        codecs = {i.get("video.codec") for i in self._video_info.values()} - {None}
        return codecs.pop() if len(codecs) == 1 else "h264"

    # -------------------------------------------------------------------------------------------- conversion
    def _open(self, ds_root: Path):
        """The source dataset, opened once per worker: its episode table is read once, not once per episode."""
        from gala_exp.lerobot import open_dataset

        key = str(ds_root)
        if key not in self._sources:
            self._sources[key] = open_dataset(ds_root, video_keys=list(self.cameras))
        return self._sources[key]

    def convert(self, unit: Unit, folder: Path) -> dict:
        from gala_exp.lerobot.stats import compute_episode_stats
        from gala_exp.lerobot.video import EncodedVideo, probe_video
        from gala_exp.lerobot.writer import EncodedEpisodeVideo, encode_episode_video

        if unit.meta.get("schema"):
            raise ConversionError(f"{unit.id}: the dataset does not have the schema {self.name} needs: "
                                  + "; ".join(unit.meta["schema"]), bad_file=unit.files[0])
        root = Path(unit.root)
        src = self._open(root / unit.meta["dataset"])
        ep = src.episode(unit.meta["episode"])
        idx = np.arange(ep.length)
        keys = [self.state_key, self.action_key, *self.keep]
        cols = src.get_frames(ep.episode_index, idx, keys)
        np.savez(folder / "frames.npz", **{k: np.asarray(cols[k]) for k in keys})
        videos, copied = {}, []
        codec = self.writer_codec
        for cam in self.cameras:
            span = ep.videos[cam]
            frames = src.get_video_frames(ep.episode_index, idx, cam)
            out = folder / f"video-{cam.rsplit('.', 1)[-1]}.mp4"
            whole = src.version.startswith("v2") and span.from_timestamp == 0
            p = probe_video(span.path) if whole else None
            if p is not None and p["codec"] == codec:  # the episode's own file: copied as it is
                shutil.copyfile(span.path, out)
                if p["num_frames"] not in (0, ep.length):
                    raise ConversionError(f"{span.path}: {p['num_frames']} frames for an episode of {ep.length}",
                                          bad_file=str(Path(span.path).relative_to(root)))
                enc = EncodedVideo(out, ep.length, p["height"], p["width"], src.info["fps"], p["codec"], p["pix_fmt"],
                                   out.stat().st_size)
                stats = compute_episode_stats({cam: frames}, {cam: {"dtype": "video"}})[cam]
                videos[cam] = EncodedEpisodeVideo(enc, stats)
                copied.append(cam)
            else:
                videos[cam] = encode_episode_video(out, frames, self.fps, codec=codec, crf=self.crf, gop=self.gop)
        return {"frames": int(ep.length), "files": {"frames": "frames.npz"}, "videos": videos, "task": unit.task,
                "checks": {"dataset": unit.meta["dataset"], "source_version": src.version, "copied": copied}}
