"""Data-pipeline benchmarks: can the GalaDataModule keep the real training step fed? (docs/design.md §4)

    python bench/data.py             # ~1-2 min on 2 CPU cores
    python bench/data.py --quick     # smoke mode, a few seconds of measuring
    python bench/data.py data.frame_cache=false   # config overrides after experiment=stage1

Settings are the main job's (`experiment=stage1`: its data config, batch, points, image size, `num_workers`, and
`torch_threads`, set as `tasks.main` sets it for the run). Data: the mini corpus when it is complete under data/mini
(`python run.py experiment=make_mini`), else small fixture datasets written to a temporary folder on the real
schemas (GR1 v2.0 with modality.json, DROID v3.0 with two cameras, human v3.0 with its hand sidecar;
gala_exp.synth.sample_datasets).

1. Loader alone: batches/s delivered by `train_dataloader()` in-process and with the config's worker processes,
   each batch finished by the on-device geometry (`make_geometry`, here on the CPU), after a warm-up (worker
   start-up and the batches it prefetched); per-sample time split into camera frames (the frame cache's read when
   `data.frame_cache` is on, else video decode + resize, which is also timed on its own), the other reads
   (state/action rows, joint vectors, hand meshes), collate and the geometry.
2. Loader beside the real step (`--model`, default gala; bench/stage1.py `measure_model`): the step on a batch
   already in memory (geometry pre-applied) vs the fit loop's iteration with the real loader (loader wait +
   make_geometry + step), and where the gap goes. Ratio = loader-alone batches/s x in-memory step seconds.
3. Video: frames/s of random-access (t, t+k) pairs through `LeRobotSource.get_video_frames` (seek to the keyframe
   before t, decode to t+k) vs decoding each pair's episode from its first frame up to t+k (the naive reader).

Prints a table with the load average (other processes share the cores) and writes bench/results/data.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results" / "data.json"
BATCH = 16


# ----------------------------------------------------------------------------------------------------- data
def mini_sources(root: Path) -> dict | None:
    """The mini corpus' sources (as conf/data/mini.yaml lists them) if the corpus is complete under `root`."""
    from omegaconf import OmegaConf

    if not (root / "corpus.json").is_file():
        return None
    cfg = OmegaConf.load(REPO / "conf" / "data" / "mini.yaml")
    node = OmegaConf.create({"paths": {"data_dir": str(root.parent)}, "seed": 42, "data": cfg})
    return OmegaConf.to_container(node.data.sources, resolve=True)


def fixture_sources(tmp: Path) -> dict:
    """Small datasets on the real schemas, sized like the mini corpus (128x128 frames, 60-frame episodes)."""
    from gala_exp.synth.sample_datasets import make_droid_v30, make_gr1_v20, make_human_v30

    make_gr1_v20(tmp / "gr1", episodes=6, length=60, image_hw=(128, 128))
    make_droid_v30(tmp / "droid", episodes=6, length=60, image_hw=(128, 128))
    make_human_v30(tmp / "human", episodes=6, length=60, image_hw=(128, 128))
    return {
        "gr1": {"embodiment": "gr1_fourier", "root": str(tmp / "gr1"), "cameras": {"ego_view": 0}},
        "droid": {"embodiment": "robotiq_2f85", "root": str(tmp / "droid"),
                  "cameras": {"observation.images.exterior_1_left": 0, "observation.images.wrist_left": 1}},
        "human": {"embodiment": "human_hand", "root": str(tmp / "human"), "cameras": {"observation.images.ego": 0}},
    }



# ----------------------------------------------------------------------------------------------------- loader
def loader_rate(dm, n_batches: int) -> tuple[float, list[dict]]:
    """Batches/s of train_dataloader() + make_geometry, after a warm-up: worker start-up and the batches the
    workers prefetched meanwhile (which would otherwise count as delivered instantly)."""
    loader = dm.train_dataloader()
    it = iter(loader)
    warm = 1 + (dm.prefetch_factor * dm.num_workers if dm.num_workers else 0)
    out = [dm.make_geometry(next(it), train=True) for _ in range(warm)]
    t0 = time.perf_counter()
    for _ in range(n_batches):
        out.append(dm.make_geometry(next(it), train=True))
    rate = n_batches / (time.perf_counter() - t0)
    del it
    return rate, out


def breakdown(dm, n_samples: int) -> dict:
    """Per-sample milliseconds: camera frames as `sample` gets them (frame cache or decode), video decode + resize
    (timed either way), other reads, collate, geometry (per sample of a batch)."""
    from gala_exp.data.collate import collate
    from gala_exp.data.sources import resize_frames

    ds = dm.datasets["train"]
    ids = [ds.locate(int(i)) for i in np.random.default_rng(0).integers(0, len(ds), n_samples)]
    for s, ep, t, g in ids[:8]:  # warm-up: open the video files, first-call initialisations
        ds.sources[s].sample(ep, t, g, ds.layout)
    t0 = time.perf_counter()
    samples = [ds.sources[s].sample(ep, t, g, ds.layout) for s, ep, t, g in ids]
    total = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s, ep, t, g in ids:  # the camera part alone, same pairs, as sample() gets it
        src = ds.sources[s]
        for key in src.cameras:
            src.camera_frames(ep, [t, g], key, dm.image_size)
    frames = time.perf_counter() - t0
    t0 = time.perf_counter()
    for s, ep, t, g in ids:  # video decode + resize, whether or not a frame cache is on
        src = ds.sources[s]
        for key in src.cameras:
            resize_frames(src.reader.get_video_frames(ep, [t, g], key), dm.image_size)
    decode = time.perf_counter() - t0
    n_batches = max(1, n_samples // BATCH)
    t0 = time.perf_counter()
    batches = [collate(samples[k * BATCH:(k + 1) * BATCH]) for k in range(n_batches)]
    t_collate = time.perf_counter() - t0
    dm.make_geometry(batches[0], train=True)  # warm-up: end-effector banks, generators
    t0 = time.perf_counter()
    for b in batches:
        dm.make_geometry(b, train=True)
    t_geom = time.perf_counter() - t0
    n = n_batches * BATCH
    return {"frames_ms": 1e3 * frames / n_samples, "decode_resize_ms": 1e3 * decode / n_samples,
            "read_other_ms": 1e3 * max(total - frames, 0.0) / n_samples,
            "collate_ms": 1e3 * t_collate / n, "geometry_ms": 1e3 * t_geom / n}


# ----------------------------------------------------------------------------------------------------- video
def decode_from_start(path: str, from_ts: float, last_ts: float, fps: float) -> int:
    """Naive reader: decode the episode from its first frame up to `last_ts`; returns frames decoded."""
    import av

    n = 0
    with av.open(path) as c:
        stream = c.streams.video[0]
        c.seek(int(from_ts / stream.time_base), stream=stream, backward=True, any_frame=False)
        for frame in c.decode(stream):
            ft = float(frame.pts * stream.time_base)
            if ft < from_ts - 0.5 / fps:
                continue
            frame.to_ndarray(format="rgb24")  # the naive reader converts every frame it walks past
            n += 1
            if ft >= last_ts - 0.5 / fps:
                break
    return n


def video_rates(dm, n_pairs: int) -> dict:
    from gala_exp.lerobot import open_dataset

    out = {}
    for src in dm.sources:
        reader = open_dataset(src.reader.root, video_keys=list(src.cameras))  # a fresh reader: no warm caches
        key = next(iter(src.cameras))
        k = dm.indices["train"][dm.sources.index(src)].k
        rng = np.random.default_rng(1)
        eps = [e for e in reader.episodes if e.length > k]
        pairs = []
        for _ in range(n_pairs):
            e = eps[int(rng.integers(len(eps)))]
            t = int(rng.integers(0, e.length - k))
            pairs.append((e, t, t + k))
        t0 = time.perf_counter()
        for e, t, g in pairs:
            reader.get_video_frames(e.episode_index, [t, g], key)
        fast = time.perf_counter() - t0
        t0 = time.perf_counter()
        walked = 0
        for e, t, g in pairs:
            span = e.videos[key]
            walked += decode_from_start(str(span.path), span.from_timestamp, span.from_timestamp + g / reader.fps,
                                        reader.fps)
        slow = time.perf_counter() - t0
        out[src.name] = {"random_access_fps": 2 * n_pairs / fast, "from_start_fps": 2 * n_pairs / slow,
                         "speedup": slow / fast, "frames_walked_per_pair_naive": walked / n_pairs,
                         "codec": reader.features[key].get("info", reader.features[key].get("video_info", {}))
                         .get("video.codec")}
    return out


# ----------------------------------------------------------------------------------------------------- main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="few repeats (smoke test)")
    ap.add_argument("--mini-root", default=str(REPO / "data" / "mini"), help="mini corpus root")
    ap.add_argument("--model", default="gala", help="the model whose real step runs beside the loader")
    ap.add_argument("--threads", type=int, default=None, help="intra-op threads (default: the config's torch_threads)")
    ap.add_argument("overrides", nargs="*", help="config overrides after experiment=stage1")
    args = ap.parse_args()
    n_batches, n_samples, n_pairs, n_steps = (4, 32, 10, 4) if args.quick else (20, 160, 60, 6)
    import hydra

    sys.path.insert(0, str(REPO / "bench"))
    from stage1 import compose, measure_model

    cfg = compose(["experiment=stage1", *args.overrides])
    threads = args.threads or cfg.get("torch_threads")
    if threads:  # as tasks.main does for the run
        torch.set_num_threads(int(threads))
    tmp = None
    sources = mini_sources(Path(args.mini_root))
    corpus, extra = "mini", {}
    if sources is None:
        tmp = tempfile.TemporaryDirectory(prefix="gala_bench_data_")
        sources = fixture_sources(Path(tmp.name))
        corpus = "fixture"
        extra = {"sources": sources, "build_if_missing": False, "frame_cache_dir": str(Path(tmp.name) / "cache")}
    workers = int(cfg.data.num_workers)

    dm0 = hydra.utils.instantiate(cfg.data, num_workers=0, **extra)
    dm0.setup()
    rate0, batches = loader_rate(dm0, n_batches)
    dmw = hydra.utils.instantiate(cfg.data, **extra)
    dmw.setup()
    ratew = loader_rate(dmw, n_batches)[0] if workers else rate0
    parts = breakdown(dm0, n_samples)

    mcfg = compose(["experiment=stage1", f"model={args.model}", *args.overrides])
    torch.manual_seed(0)
    model = hydra.utils.instantiate(mcfg.model)
    model.log = lambda *a, **k: None  # outside a Trainer; logging is not what is timed
    model.log_dict = lambda *a, **k: None
    fed = measure_model(dmw, model, batches, n_steps, rounds=3 if args.quick else 5, warmup=4)
    step = fed["in_memory_step_s"]
    video = video_rates(dm0, n_pairs)
    load = os.getloadavg()

    bs, image = dm0.batch_size, list(dm0.image_size)
    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "torch": torch.__version__,
                    "torch_threads": torch.get_num_threads(), "device": "cpu", "load_avg": load},
        "corpus": corpus,
        "sources": list(dm0.source_names),
        "settings": {"batch_size": bs, "num_points": dm0.num_points, "image_size": image,
                     "num_views": dm0.num_views, "workers": workers, "frame_cache": dm0.frame_cache,
                     "model": args.model, "overrides": list(args.overrides), "quick": args.quick},
        "loader": {"batches_per_s_in_process": rate0, f"batches_per_s_{workers}_workers": ratew,
                   "per_sample_ms": parts},
        "step_beside_loader": fed,
        "ratio_loader_over_step": {"in_process": rate0 * step, f"{workers}_workers": ratew * step},
        "video": video,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")

    print(f"data benchmark ({corpus} corpus: {', '.join(dm0.source_names)}; batch {bs}, N={dm0.num_points}, "
          f"{image[0]}x{image[1]}, {dm0.num_views} views, frame cache {'on' if dm0.frame_cache else 'off'}; "
          f"{os.cpu_count()} CPUs, {torch.get_num_threads()} torch threads; load avg {load[0]:.2f} {load[1]:.2f} "
          f"{load[2]:.2f}, other processes share the cores)")
    rows = [
        ("loader alone, in process", f"{rate0:7.2f} batches/s", f"ratio {rate0 * step:5.2f} x step"),
        (f"loader alone, {workers} workers", f"{ratew:7.2f} batches/s", f"ratio {ratew * step:5.2f} x step"),
        (f"{args.model} step, in memory", f"{1e3 * step:7.1f} ms/step", "geometry pre-applied"),
        (f"{args.model} step, real loader", f"{1e3 * fed['real_loader_s']:7.1f} ms/step",
         (f"{100 * fed['gap_fraction']:+.1f}%: wait {1e3 * fed['wait_s']:.1f} + geometry "
          f"{1e3 * fed['geometry_s']:.1f} + step slower {1e3 * fed['step_slowdown_s']:.1f} ms")),
    ]
    for name, a, b in rows:
        print(f"  {name:<30}{a:<22}{b}")
    print("  per sample (ms):  " + "  ".join(f"{k[:-3]} {v:.2f}" for k, v in parts.items()))
    print(f"  {'video (t, t+k) pairs':<30}{'random access':>14}{'from start':>12}{'speedup':>9}")
    for name, v in video.items():
        print(f"  {name:<30}{v['random_access_fps']:>10.0f} f/s{v['from_start_fps']:>8.0f} f/s"
              f"{v['speedup']:>8.1f}x")
    print(f"wrote {RESULTS.relative_to(REPO)}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
