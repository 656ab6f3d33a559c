"""Preparing releases on the engine: one Ray worker against two, for the converters and the hand reconstruction.

    python bench/prepare.py                 # EgoDex + HOI4D fixtures, the landmark reconstructor; ~5 min on 2 cores
    python bench/prepare.py --quick         # smaller fixtures (a smoke run)

1. converters (``gala_exp.prepare.pipeline.prepare``, engine="ray"): an EgoDex fixture (decode, the ARKit joints
   fitted with the hand model, encode), a HOI4D fixture (decode, MANO posed from the pickles, encode), both written
   by ``gala_exp.synth.releases`` at the stored size (a real release decodes 1080p: more per frame), and a
   RoboCasa-GR1 LeRobot v2.0 dataset (the port: parquet rewritten, mp4s copied), converted with ``workers=1`` and
   ``workers=2`` into fresh folders; the manifest's conversion wall time (``ray.init`` excluded), frames/s, the
   engine's start-up (workers made, the converter built in each: the time to the first finished episode) and the
   steady rate after it (what a release of thousands of episodes sees), and the stored bytes per frame (videos,
   hand sidecar, tables, meta).
2. a real release's decode: 1920 x 1080 h264 decoded and resized to the stored size, one thread.
3. the reconstruction: ``gala_exp.hands.landmarks.MediaPipeHands`` (the embedded default of the video route) as a
   Ray Data actor pool of 1 and 2 actors over chunks of a video with hands in it — the mini corpus's human video
   (``data/mini/human``, made by ``python run.py experiment=make_mini``) — frames/s and per core.

Every worker is pinned to one thread (the engine's ``OMP_NUM_THREADS=1``; MediaPipe's own interpreter runs its
graph in the worker's subprocess). Writes bench/results/prepare.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results" / "prepare.json"
REPO = Path(__file__).resolve().parents[1]


def converters(tmp: Path, episodes: int, frames: int, size: tuple[int, int]) -> dict:
    from gala_exp.hands.mano import ManoModel
    from gala_exp.prepare.egodex import EgoDex
    from gala_exp.prepare.hoi4d import HOI4D
    from gala_exp.prepare.pipeline import prepare
    from gala_exp.synth.releases import write_egodex_release, write_hoi4d_release, write_mano_model

    mano = tmp / "mano"
    write_mano_model(mano / "MANO_RIGHT.pkl", side="right", seed=1)
    write_mano_model(mano / "MANO_LEFT.pkl", side="left", seed=2)
    write_egodex_release(tmp / "egodex", episodes=episodes, frames=frames, image_size=size, seed=0)
    write_hoi4d_release(tmp / "hoi4d", *[ManoModel.load(mano / f"MANO_{s}.pkl") for s in ("RIGHT", "LEFT")],
                        sequences=episodes, frames=frames, image_size=size, seed=0)
    from gala_exp.prepare.lerobot_port import LeRobotPort
    from gala_exp.synth.sample_datasets import make_gr1_v20

    make_gr1_v20(tmp / "robocasa_gr1" / "gr1_unified.PnPCupToDrawerClose", episodes=episodes, length=frames,
                 image_hw=(256, 256))
    gr1 = {"versions": ["v2.0", "v2.1"], "fps": 20, "state_dim": 44, "action_dim": 44}
    out = {}
    for name, make in (("egodex", lambda: EgoDex(image_size=size)), ("hoi4d", lambda: HOI4D(mano, image_size=size)),
                       ("robocasa_gr1", lambda: LeRobotPort("robocasa_gr1", cameras=["observation.images.ego_view"],
                                                            expect=gr1))):
        row = {}
        for workers in (1, 2):
            dest = tmp / f"{name}_w{workers}"
            m = prepare(make(), tmp / name, dest / "ds", dest / "work", engine="ray", workers=workers,
                        progress=False)
            if m["ok"] < episodes // 2:  # a fixture episode may be refused (its random hands leave the view)
                raise RuntimeError(f"{name}: {m['ok']}/{episodes} episodes converted: {m['errors'][:2]}")
            row[f"workers{workers}"] = {"convert_wall_s": m["convert_wall_s"], "frames": m["frames"], "ok": m["ok"],
                                        "frames_per_s": m["convert_frames_per_s"],
                                        "first_result_s": m["first_result_s"],
                                        "steady_frames_per_s": m["steady_frames_per_s"]}
            if workers == 1:  # what the dataset stores per frame: its videos, its hand sidecar, the rest
                sizes = {part: sum(f.stat().st_size for f in (dest / "ds" / part).rglob("*") if f.is_file())
                         for part in ("videos", "hands", "data", "meta")}
                row["bytes_per_frame"] = {k: v / m["frames"] for k, v in sizes.items()}
        row["speedup"] = row["workers1"]["convert_wall_s"] / row["workers2"]["convert_wall_s"]
        row["steady_speedup"] = row["workers2"]["steady_frames_per_s"] / row["workers1"]["steady_frames_per_s"]
        out[name] = row
    return out


class _Landmarker:
    """A Ray Data actor: one MediaPipeHands, a chunk of frames per call (its frames from a shared .npy file)."""

    def __init__(self, frames_path: str) -> None:
        from gala_exp.contracts.rollout import one_thread_per_worker
        from gala_exp.hands.landmarks import MediaPipeHands

        one_thread_per_worker()
        self.frames = np.load(frames_path, mmap_mode="r")
        self.estimator = MediaPipeHands()

    def __call__(self, row: dict) -> dict:
        lm = self.estimator(np.ascontiguousarray(self.frames[row["start"]:row["stop"]]))
        return {"start": row["start"], "detected": int(lm.detected.sum())}


def reconstruction(tmp: Path, frames: np.ndarray, chunk: int) -> dict:
    import ray

    path = tmp / "frames.npy"
    np.save(path, frames)
    rows = [{"start": s, "stop": min(s + chunk, len(frames))} for s in range(0, len(frames), chunk)]
    out = {"frames": int(len(frames)), "chunk": chunk, "frame_size": list(frames.shape[1:3])}
    for workers in (1, 2):
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False,
                 runtime_env={"env_vars": {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}})
        try:
            ctx = ray.data.DataContext.get_current()
            ctx.enable_progress_bars = False
            warm = ray.data.from_items(rows[:workers], override_num_blocks=workers)  # actors built, models loaded
            list(warm.map(_Landmarker, fn_constructor_kwargs={"frames_path": str(path)},
                          compute=ray.data.ActorPoolStrategy(size=workers), num_cpus=1).iter_rows())
            ds = ray.data.from_items(rows, override_num_blocks=len(rows))
            t0 = time.perf_counter()
            got = list(ds.map(_Landmarker, fn_constructor_kwargs={"frames_path": str(path)},
                              compute=ray.data.ActorPoolStrategy(size=workers), num_cpus=1).iter_rows())
            wall = time.perf_counter() - t0
        finally:
            ray.shutdown()
        out[f"workers{workers}"] = {"wall_s": wall, "frames_per_s": len(frames) / wall,
                                    "frames_per_s_per_worker": len(frames) / wall / workers,
                                    "hands_detected": sum(r["detected"] for r in got)}
    out["speedup"] = out["workers1"]["wall_s"] / out["workers2"]["wall_s"]
    return out


def rendered_bytes_per_pixel() -> float | None:
    """Stored h264 bytes per pixel of the mini corpus's rendered human video (textured scenes, the project's own
    encoder settings): the fixtures' flat colours compress far better than footage; a render still better than a
    camera's (a lower bound for Table VIII's videos)."""
    root = REPO / "data" / "mini" / "human"
    if not (root / "meta" / "info.json").is_file():
        return None
    info = json.loads((root / "meta" / "info.json").read_text())
    pixels = sum(int(np.prod(f["shape"][:2])) for f in info["features"].values() if f.get("dtype") == "video")
    size = sum(p.stat().st_size for p in (root / "videos").rglob("*.mp4"))
    return size / (int(info["total_frames"]) * pixels)


def mini_human_frames(limit: int) -> np.ndarray | None:
    from gala_exp.lerobot import open_dataset

    root = REPO / "data" / "mini" / "human"
    if not (root / "meta" / "info.json").is_file():
        return None
    ds = open_dataset(root)
    key = ds.video_keys[0]
    frames, ep = [], 0
    while sum(len(f) for f in frames) < limit and ep < ds.num_episodes:
        n = ds.episode(ep).length
        frames.append(ds.get_video_frames(ep, np.arange(n), key))
        ep += 1
    return np.concatenate(frames)[:limit]


def decode_1080p(tmp: Path, frames: int, size: tuple[int, int]) -> dict:
    """A real release's first cost: decoding its 1920 x 1080 h264 video and resizing to the stored size, one thread
    (the fixtures above are written at the stored size). The clip: a moving pattern with a little noise."""
    from gala_exp.contracts.rollout import one_thread_per_worker
    from gala_exp.lerobot.video import encode_video, iter_frames

    one_thread_per_worker()
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:1080, 0:1920]
    clip = np.empty((frames, 1080, 1920, 3), np.uint8)
    for t in range(frames):
        base = ((x + 8 * t) // 40 + (y + 3 * t) // 40) % 2 * 120 + 60
        clip[t] = np.clip(base[..., None] + rng.normal(0, 6, (1080, 1920, 1)), 0, 255).astype(np.uint8)
    path = tmp / "clip1080.mp4"
    encode_video(path, clip, 30.0)
    t0 = time.perf_counter()
    n = sum(1 for _ in iter_frames(path, size))
    wall = time.perf_counter() - t0
    return {"frames": n, "wall_s": wall, "frames_per_s": n / wall, "mp4_bytes_per_frame": path.stat().st_size / n}


#: Table VIII (frames over all retained camera streams) and how each source is prepared here
TABLE_VIII = (("DROID", 27_044_326, "port", False), ("EgoDex", 15_649_158, "egodex", True),
              ("HOI4D", 891_600, "hoi4d", True), ("RoboCasa-GR1", 5_820_277, "port", False),
              ("V2R-Robot", 987_915, "port", False), ("V2R-Human", 231_727, "egodex", True))
#: pixels of a stored frame: the human videos at image_size 240 x 426; DROID's ports keep 320 x 180 (copied);
#: RoboCasa-GR1's ego_view is 256 x 256 (its meta); V2R's robot video is not public (costed at 240 x 426)
PIXELS = {"DROID": 320 * 180, "EgoDex": 240 * 426, "HOI4D": 240 * 426, "RoboCasa-GR1": 256 * 256,
          "V2R-Robot": 240 * 426, "V2R-Human": 240 * 426}
#: WiLoR's throughput on one A100-class GPU (frames/s), as its authors report it; not measured here
WILOR_FPS = (15.0, 20.0)


def cost_model(res: dict) -> str:
    """Table VIII's preparation from the rates measured in ``res`` (this script's results): per source the CPU
    core-hours (a 1080p decode for the video releases + the converter's own per-frame work, one core each), the
    hand reconstruction on GPUs (WiLoR, its authors' rate) or on CPU cores (the landmark route, measured), and the
    stored bytes (videos at the rendered footage's bytes per pixel, a lower bound; the hand sidecar as measured);
    then the cluster that does it in a day."""
    conv = res["converters"]

    def rate(name):  # one worker's steady rate (a release's thousands of episodes: the start-up is paid once)
        w = conv[name]["workers1"]
        return w["steady_frames_per_s"] or w["frames_per_s"]

    per_frame = {"port": 1 / rate("robocasa_gr1"), "egodex": 1 / rate("egodex"), "hoi4d": 1 / rate("hoi4d")}
    decode = 1 / res["decode_1080p"]["frames_per_s"]
    rec = res.get("reconstruction")
    landmark = 1 / rec["workers1"]["frames_per_s"] if isinstance(rec, dict) else None
    bpp = res.get("rendered_video_bytes_per_pixel")
    if bpp is None:
        raise ValueError("the cost model needs the rendered video's bytes per pixel (data/mini/human)")
    hand_b = conv["hoi4d"]["bytes_per_frame"]["hands"]  # MANO's 778 vertices, float16 offsets, 2 hands
    lines = ["| source | frames | route | CPU core-hours | reconstruction: WiLoR GPU-hours / landmark core-hours "
             "| stored (videos + hands) |", "|---|---|---|---|---|---|"]
    tot = {"cpu": 0.0, "gpu": [0.0, 0.0], "lm": 0.0, "bytes": 0.0, "human": 0}
    for name, frames, route, human in TABLE_VIII:
        cpu = frames * (per_frame[route] + (decode if human else 0.0)) / 3600
        stored = frames * (bpp * PIXELS[name] + (hand_b if human else 0.0))
        tot["cpu"] += cpu
        tot["bytes"] += stored
        recon = "-"
        if human:
            gpu = [frames / f / 3600 for f in WILOR_FPS[::-1]]
            tot["gpu"] = [a + b for a, b in zip(tot["gpu"], gpu)]
            tot["human"] += frames
            lm = frames * landmark / 3600 if landmark else None
            if lm:
                tot["lm"] += lm
            recon = f"{gpu[0]:,.0f}-{gpu[1]:,.0f} / " + (f"{lm:,.0f}" if lm else "not measured")
        lines.append(f"| {name} | {frames:,} | {route} | {cpu:,.0f} | {recon} | {stored / 1e9:,.0f} GB |")
    lines.append(f"| **total** | {sum(f for _, f, _, _ in TABLE_VIII):,} | | **{tot['cpu']:,.0f}** | "
                 f"**{tot['gpu'][0]:,.0f}-{tot['gpu'][1]:,.0f}** / {tot['lm']:,.0f} | "
                 f"**{tot['bytes'] / 1e12:,.2f} TB** |")
    day = 24.0
    lines.append("")
    lines.append(f"In a day: {tot['cpu'] / day:,.0f} cores for the conversion, and for the {tot['human']:,} human "
                 f"frames' hands {tot['gpu'][0] / day:,.1f}-{tot['gpu'][1] / day:,.1f} GPUs (WiLoR at "
                 f"{WILOR_FPS[0]:g}-{WILOR_FPS[1]:g} frames/s each) or {tot['lm'] / day:,.0f} more cores (the "
                 "landmark route).")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--episodes", type=int, default=24, help="per converter fixture")
    parser.add_argument("--frames", type=int, default=48, help="per episode (the EgoDex fixture's random hands "
                        "drift out of view in long ones)")
    args = parser.parse_args()
    from gala_exp.hands.landmarks import MediaPipeHands

    episodes, frames, size = (2, 20, (120, 214)) if args.quick else (args.episodes, args.frames, (240, 426))
    res: dict = {"cpus": os.cpu_count(), "loadavg_before": os.getloadavg()[0], "quick": args.quick}
    with tempfile.TemporaryDirectory(prefix="bench_prepare_") as tmp:
        tmp = Path(tmp)
        res["converters"] = converters(tmp, episodes, frames, size)
        res["decode_1080p"] = decode_1080p(tmp, 30 if args.quick else 90, size)
        res["rendered_video_bytes_per_pixel"] = rendered_bytes_per_pixel()
        video = mini_human_frames(96 if args.quick else 384)
        if video is None:
            res["reconstruction"] = "skipped: no data/mini/human (python run.py experiment=make_mini)"
        elif not MediaPipeHands().available():
            res["reconstruction"] = "skipped: no .venv-hands (bash scripts/env.sh)"
        else:
            res["reconstruction"] = reconstruction(tmp, video, 16 if args.quick else 32)
    res["loadavg_after"] = os.getloadavg()[0]
    print(f"load {res['loadavg_before']:.2f} -> {res['loadavg_after']:.2f} on {res['cpus']} CPUs")
    print("| what | 1 worker | 2 workers | speedup (wall / steady) |\n|---|---|---|---|")
    for name, row in res["converters"].items():
        w1, w2 = row["workers1"], row["workers2"]
        print(f"| {name} converter, {episodes} x {frames} frames | {w1['convert_wall_s']:.1f} s "
              f"({w1['frames_per_s']:.1f} frames/s; start-up {w1['first_result_s']:.1f} s, then "
              f"{w1['steady_frames_per_s']:.1f}/s) | {w2['convert_wall_s']:.1f} s ({w2['frames_per_s']:.1f} frames/s; "
              f"start-up {w2['first_result_s']:.1f} s, then {w2['steady_frames_per_s']:.1f}/s) | "
              f"{row['speedup']:.2f}x / {row['steady_speedup']:.2f}x |")
    for name, row in res["converters"].items():
        print(f"{name}: bytes per frame " + ", ".join(f"{k} {v:,.0f}" for k, v in row["bytes_per_frame"].items()))
    d = res["decode_1080p"]
    print(f"decode 1920x1080 h264 -> {size[1]}x{size[0]}, one thread: {d['frames_per_s']:.1f} frames/s "
          f"({d['mp4_bytes_per_frame']:,.0f} bytes a 1080p frame)")
    r = res["reconstruction"]
    if isinstance(r, dict):
        print(f"| MediaPipe landmarker, {r['frames']} frames {r['frame_size'][1]}x{r['frame_size'][0]} "
              f"(mini human video), chunks of {r['chunk']} | {r['workers1']['wall_s']:.1f} s "
              f"({r['workers1']['frames_per_s']:.1f} frames/s) | {r['workers2']['wall_s']:.1f} s "
              f"({r['workers2']['frames_per_s']:.1f} frames/s) | {r['speedup']:.2f}x |")
    else:
        print(f"reconstruction {r}")
    print("\nTable VIII's preparation from these rates (docs/design.md §4c):\n" + cost_model(res))
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
