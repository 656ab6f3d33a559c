"""Video encoding and frame-accurate random-access decoding with PyAV, as LeRobot datasets store camera streams.

LeRobot keeps every camera as mp4 (AV1 from libsvtav1 in lerobot >= 0.2, H.264 in GR00T's v2.0 data) with a very
short GOP (`g=2`), so any frame is at most one keyframe away. Training samples a few frames per episode (a start
and a goal), so decoding an episode from its first frame would waste almost all the work: `decode_frames` seeks
to the keyframe at or before the first requested timestamp and decodes forward only as far as the last one,
re-seeking when requested frames are far apart.

Timestamps are seconds on the stream's presentation clock (`frame.pts * time_base`). A requested timestamp is
matched to the nearest decoded frame and must lie within `tolerance_s` of it, as `lerobot`'s own decoders
require; anything else is a `VideoDecodeError` naming the file, never a silently wrong frame.

Encoding writes to a temporary file beside the target and renames it on success, so a crash never leaves a
truncated mp4 under the final name.
"""

from __future__ import annotations

import logging
import os
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import av
import numpy as np
from av.video.reformatter import VideoReformatter

log = logging.getLogger(__name__)

__all__ = [
    "ContainerCache",
    "EncodedVideo",
    "VideoDecodeError",
    "available_codecs",
    "concat_videos",
    "decode_all",
    "decode_frames",
    "encode_video",
    "encoder_name",
    "iter_frames",
    "probe_video",
]

# Codec names as LeRobot writes them in info.json -> PyAV encoders to try, in order of preference.
_ENCODERS: dict[str, tuple[str, ...]] = {
    "h264": ("libx264", "h264"),
    "av1": ("libsvtav1", "libaom-av1", "librav1e"),
    "hevc": ("libx265",),
}


class VideoDecodeError(ValueError):
    """A video file is missing, unreadable, or lacks a frame within tolerance of a requested timestamp."""


def _has_encoder(name: str) -> bool:
    try:
        av.codec.Codec(name, "w")
    except Exception:  # noqa: BLE001 - PyAV raises several types for unknown codecs
        return False
    return True


def encoder_name(codec: str) -> str:
    """The PyAV encoder used for a LeRobot codec name (`"h264"`, `"av1"`, `"hevc"`); ValueError if none exists."""
    if codec not in _ENCODERS:
        raise ValueError(f"unknown video codec {codec!r}; choose one of {sorted(_ENCODERS)}")
    for name in _ENCODERS[codec]:
        if _has_encoder(name):
            return name
    raise ValueError(f"no encoder for codec {codec!r} in this PyAV build (tried {list(_ENCODERS[codec])})")


def available_codecs() -> list[str]:
    """LeRobot codec names this PyAV build can encode, e.g. `["h264", "av1"]`."""
    out = []
    for codec in _ENCODERS:
        try:
            encoder_name(codec)
        except ValueError:
            continue
        out.append(codec)
    return out


@dataclass(frozen=True)
class EncodedVideo:
    """What an encode produced: the path, its size, and the numbers LeRobot records in info.json."""

    path: Path
    num_frames: int
    height: int
    width: int
    fps: float | int  # as given to the encoder: lerobot records an int fps as int
    codec: str  # as the stream reports it: "h264", "av1"
    pix_fmt: str
    size_bytes: int

    def info(self) -> dict:
        """The `features[key]["info"]` block LeRobot v3.0 writes for a video feature (same keys, same order)."""
        return {
            "video.height": self.height,
            "video.width": self.width,
            "video.codec": self.codec,
            "video.pix_fmt": self.pix_fmt,
            "video.is_depth_map": False,
            "video.fps": self.fps,
            "video.channels": 3,
            "has_audio": False,
        }


def _tmp_path(path: Path) -> Path:
    # Same directory (so the rename is atomic), unique per process, keeps ".mp4" so tools can identify it.
    return path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")


def _fps_fraction(fps: float) -> Fraction:
    return Fraction(fps).limit_denominator(1001)


def encode_video(
    path: str | Path,
    frames: np.ndarray,
    fps: float,
    *,
    codec: str = "h264",
    crf: int | None = None,
    gop: int = 2,
    pix_fmt: str = "yuv420p",
    preset: str | None = None,
) -> EncodedVideo:
    """Encode `frames: (T, H, W, 3) uint8` RGB into an mp4 at `path` (atomic: tmp file + rename).

    `codec` is the LeRobot name ("h264" default, "av1" as lerobot writes when libsvtav1 exists). `gop=2` is
    lerobot's keyframe interval: cheap random access at the cost of size. `crf` defaults to lerobot's 30 for AV1
    and 23 for H.264. yuv420p needs even H and W.
    """
    path = Path(path)
    frames = np.asarray(frames)
    if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"{path}: frames must be uint8 (T, H, W, 3), got {frames.dtype} {frames.shape}")
    t, h, w, _ = frames.shape
    if t == 0:
        raise ValueError(f"{path}: cannot encode a video with no frames")
    if pix_fmt == "yuv420p" and (h % 2 or w % 2):
        raise ValueError(f"{path}: yuv420p needs even height and width, got {h}x{w}")
    enc = encoder_name(codec)
    if crf is None:
        crf = 30 if codec == "av1" else 23
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(path)
    try:
        with av.open(str(tmp), mode="w", format="mp4") as container:
            stream = container.add_stream(enc, rate=_fps_fraction(fps))
            stream.width, stream.height, stream.pix_fmt = w, h, pix_fmt
            stream.codec_context.gop_size = gop
            # One encoder thread: libx264's frame threading makes the output depend on scheduling (measured: 2-4
            # distinct files from 20 encodings of the same frames), and the mini corpus must be reproducible.
            stream.codec_context.thread_count = 1
            options = {"crf": str(crf)}
            if enc == "libsvtav1":
                os.environ.setdefault("SVT_LOG", "1")  # SVT-AV1 prints its banner per encoder otherwise
                options["preset"] = preset or "12"  # fastest SVT preset; lerobot also favours speed here
                options["svtav1-params"] = f"keyint={gop}"
            elif preset is not None:
                options["preset"] = preset
            stream.options = options
            for img in frames:
                for packet in stream.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
                    container.mux(packet)
            for packet in stream.encode():  # flush delayed frames
                container.mux(packet)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    info = probe_video(path)
    return EncodedVideo(path, t, h, w, fps, info["codec"], pix_fmt, path.stat().st_size)


def concat_videos(
    inputs: Sequence[str | Path], output: str | Path, *, starts_s: Sequence[float | Fraction] | None = None
) -> Path:
    """Concatenate mp4 files of identical encoding into `output` by remuxing packets (no re-encode).

    Input k's timestamps are shifted to start at `starts_s[k]` seconds (default: where input k-1 ended), the
    layout of a LeRobot v3.0 video file holding several episodes back to back. Atomic (tmp + rename).
    """
    inputs = [Path(p) for p in inputs]
    if not inputs:
        raise ValueError("concat_videos needs at least one input")
    if starts_s is not None and len(starts_s) != len(inputs):
        raise ValueError(f"starts_s has {len(starts_s)} entries for {len(inputs)} inputs")
    output = Path(output)
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_path(output)
    try:
        with av.open(str(tmp), mode="w", format="mp4") as out:
            out_stream = None
            offset = Fraction(0)  # seconds already written
            for k, src in enumerate(inputs):
                if starts_s is not None:
                    offset = Fraction(starts_s[k])
                with av.open(str(src)) as inp:
                    in_stream = inp.streams.video[0]
                    if out_stream is None:
                        # opaque: copy the codec parameters as they are (the decoder, e.g. libdav1d, is no encoder).
                        out_stream = out.add_stream_from_template(in_stream, opaque=True)
                    tb = in_stream.time_base
                    shift = round(offset / tb)
                    end = offset
                    for packet in inp.demux(in_stream):
                        if packet.dts is None and packet.pts is None:
                            continue  # the flush packet PyAV yields at EOF
                        packet.pts = None if packet.pts is None else packet.pts + shift
                        packet.dts = None if packet.dts is None else packet.dts + shift
                        if packet.pts is not None:
                            end = max(end, (packet.pts + (packet.duration or 0)) * tb)
                        packet.stream = out_stream
                        out.mux(packet)
                    offset = end
        os.replace(tmp, output)
    finally:
        if tmp.exists():
            tmp.unlink()
    return output


def probe_video(path: str | Path) -> dict:
    """`{"codec", "height", "width", "fps", "pix_fmt", "num_frames", "duration_s"}` of the first video stream."""
    path = Path(path)
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                raise VideoDecodeError(f"{path}: no video stream")
            s = container.streams.video[0]
            cc = s.codec_context
            duration = None
            if s.duration is not None:
                duration = float(s.duration * s.time_base)
            return {
                "codec": s.codec.canonical_name,  # "av1", not the decoder's name ("libdav1d")
                "height": cc.height,
                "width": cc.width,
                "fps": float(s.average_rate) if s.average_rate else None,
                "pix_fmt": cc.pix_fmt,
                "num_frames": s.frames,
                "duration_s": duration,
            }
    except av.error.FFmpegError as e:
        raise VideoDecodeError(f"{path}: unreadable video ({e})") from e


class ContainerCache:
    """Open PyAV input containers, reused across calls, at most `max_open` (least recently used closed first).

    Fork-safe: containers are opened lazily and keyed by the process id, so a DataLoader worker never reads
    through a file descriptor inherited from its parent (shared file offsets would corrupt both readers). Decoders
    run single-threaded (`threads=1`, the default): an FFmpeg codec context with a thread pool, inherited across
    fork and freed in the child, joins threads that do not exist there and hangs the worker (measured with PyAV
    18.1 in a DataLoader). Workers are the parallelism. Not thread-safe: use one per thread/worker.
    """

    def __init__(self, max_open: int = 16, threads: int = 1):
        self.max_open = max_open
        self.threads = threads
        self._pid = os.getpid()
        self._open: OrderedDict[str, av.container.InputContainer] = OrderedDict()
        self._reformatter: VideoReformatter | None = None

    def _check_pid(self) -> None:
        if os.getpid() != self._pid:
            # Inherited from the parent across fork: forget (do not close, the parent still uses them).
            self._open = OrderedDict()
            self._reformatter = None
            self._pid = os.getpid()

    def to_rgb(self, frame: av.VideoFrame) -> np.ndarray:
        """frame -> (H, W, 3) uint8 RGB through this process's own swscale context.

        `frame.to_ndarray()` goes through a reformatter PyAV shares process-wide; after a fork its swscale
        thread pool is gone and the first conversion in a DataLoader worker deadlocks (measured, PyAV 18.1).
        One single-threaded reformatter per process avoids that; workers are the parallelism.
        """
        self._check_pid()
        if self._reformatter is None:
            self._reformatter = VideoReformatter()
        return self._reformatter.reformat(frame, format="rgb24", threads=1).to_ndarray()

    def get(self, path: str | Path) -> av.container.InputContainer:
        self._check_pid()
        key = str(path)
        c = self._open.get(key)
        if c is not None:
            self._open.move_to_end(key)
            return c
        if not Path(key).is_file():
            raise VideoDecodeError(f"video file missing: {key}")
        try:
            c = av.open(key)
            if not c.streams.video:
                c.close()
                raise VideoDecodeError(f"{key}: no video stream")
            cc = c.streams.video[0].codec_context
            cc.thread_count = self.threads
            if self.threads == 1:
                cc.thread_type = "NONE"
        except av.error.FFmpegError as e:
            raise VideoDecodeError(f"corrupt or unreadable video file {key}: {e}") from e
        self._open[key] = c
        while len(self._open) > self.max_open:
            _, old = self._open.popitem(last=False)
            old.close()
        return c

    def drop(self, path: str | Path) -> None:
        c = self._open.pop(str(path), None)
        if c is not None and os.getpid() == self._pid:
            c.close()

    def close(self) -> None:
        if os.getpid() == self._pid:
            for c in self._open.values():
                c.close()
        self._open = OrderedDict()

    def __getstate__(self):  # pickled into spawned workers: start empty there
        return {"max_open": self.max_open, "threads": self.threads}

    def __setstate__(self, state):
        self.__init__(state["max_open"], state.get("threads", 1))


def _clusters(times: np.ndarray, max_gap_s: float) -> list[np.ndarray]:
    """Split sorted `times` where consecutive requests are more than `max_gap_s` apart (re-seek there)."""
    if len(times) == 0:
        return []
    cut = np.nonzero(np.diff(times) > max_gap_s)[0] + 1
    return np.split(times, cut)


def decode_frames(
    path: str | Path,
    timestamps: Iterable[float],
    *,
    tolerance_s: float = 1e-4,
    cache: ContainerCache | None = None,
    max_gap_s: float = 1.0,
) -> np.ndarray:
    """Decode the frames shown at `timestamps` (seconds) -> `(T, H, W, 3) uint8` RGB, in the order asked.

    Seeks to the keyframe at or before each cluster of requests and decodes forward, converting to RGB only the
    frames that are returned. Requests more than `max_gap_s` apart are served by separate seeks. Raises
    `VideoDecodeError` if a timestamp has no frame within `tolerance_s`, or the file is missing/corrupt.
    """
    path = Path(path)
    ts = np.asarray(list(timestamps), dtype=np.float64)
    own = cache is None
    cache = cache or ContainerCache(max_open=1)
    try:
        container = cache.get(path)
        try:
            found = _decode_sorted(container, np.unique(ts), tolerance_s, max_gap_s, path, cache.to_rgb)
        except av.error.FFmpegError as e:
            cache.drop(path)
            raise VideoDecodeError(f"corrupt video file {path}: {e}") from e
    finally:
        if own:
            cache.close()
    return np.stack([found[float(t)] for t in ts]) if len(ts) else np.zeros((0, 0, 0, 3), np.uint8)


def _decode_sorted(container, targets: np.ndarray, tol: float, max_gap_s: float, path: Path, to_rgb) -> dict:
    stream = container.streams.video[0]
    tb = stream.time_base
    start = float(stream.start_time * tb) if stream.start_time is not None else 0.0
    out: dict[float, np.ndarray] = {}
    for cluster in _clusters(targets, max_gap_s):
        best = _decode_cluster(container, stream, cluster, tol, tb, max(cluster[0] - tol, start), to_rgb)
        if best is None:  # the seek landed after the first target (odd index): decode from the start
            log.debug("%s: seek to %.4fs overshot; decoding from the file start", path, cluster[0])
            best = _decode_cluster(container, stream, cluster, tol, tb, start, to_rgb, from_start=True)
        for t, (diff, ft, img) in zip(cluster, best):
            if img is None or diff > tol:
                near = "no frame decoded" if ft is None else f"nearest frame at {ft:.6f}s"
                raise VideoDecodeError(
                    f"{path}: no frame within tolerance {tol}s of timestamp {t:.6f}s ({near}); "
                    "the video and the data timestamps disagree (wrong fps, truncated video, or a too small "
                    "tolerance_s)"
                )
            out[float(t)] = img
    return out


def _decode_cluster(container, stream, cluster, tol, tb, seek_s, to_rgb, from_start=False):
    """Best (|dt|, frame time, rgb) per target in `cluster`, or None if decoding began after cluster[0] + tol."""
    container.seek(int(seek_s / tb) if not from_start else (stream.start_time or 0), stream=stream,
                   backward=True, any_frame=False)
    best: list[list] = [[np.inf, None, None] for _ in cluster]
    last = cluster[-1]
    first = True
    for packet in container.demux(stream):
        for frame in packet.decode():
            ft = frame.time if frame.time is not None else float(frame.pts * tb)
            if first:
                first = False
                if ft > cluster[0] + tol and not from_start:
                    return None
            # Only frames within tolerance of a target are converted to RGB (once, shared between targets);
            # the others on the way from the keyframe are decoded but never converted.
            img = None
            for b, t in zip(best, cluster):
                d = abs(ft - t)
                if d < b[0]:
                    if d <= tol and img is None:
                        img = to_rgb(frame)
                    b[:] = [d, ft, img if d <= tol else None]
            if ft > last + tol:
                return best
    return best


def decode_all(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Every frame of a file in order, decoded sequentially from the start -> (frames (T,H,W,3) uint8, times (T,))."""
    path = Path(path)
    frames, times = [], []
    reformatter = VideoReformatter()  # not PyAV's shared one: see ContainerCache.to_rgb
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            for frame in container.decode(stream):
                frames.append(reformatter.reformat(frame, format="rgb24", threads=1).to_ndarray())
                times.append(frame.time if frame.time is not None else float(frame.pts * stream.time_base))
    except av.error.FFmpegError as e:
        raise VideoDecodeError(f"corrupt video file {path}: {e}") from e
    return np.stack(frames), np.asarray(times)


def iter_frames(path: str | Path, size: tuple[int, int] | None = None):
    """Decode a file's frames in order, one at a time -> (uint8 (H, W, 3) RGB, time in s); resized to `size`
    (height, width) by the decoder's scaler (bicubic, as the reformat), so a 1080p release is never held at full
    size. Raises VideoDecodeError on a corrupt file."""
    path = Path(path)
    reformatter = VideoReformatter()
    kwargs = {} if size is None else {"height": int(size[0]), "width": int(size[1]), "interpolation": "BICUBIC"}
    try:
        with av.open(str(path)) as container:
            stream = container.streams.video[0]
            for frame in container.decode(stream):
                rgb = reformatter.reformat(frame, format="rgb24", threads=1, **kwargs).to_ndarray()
                yield rgb, (frame.time if frame.time is not None else float(frame.pts * stream.time_base))
    except av.error.FFmpegError as e:
        raise VideoDecodeError(f"corrupt video file {path}: {e}") from e
