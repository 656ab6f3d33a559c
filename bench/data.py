"""Data-pipeline benchmarks: can the GalaDataModule keep a training step fed? (DESIGN §2, §6)

    /work/main/.venv/bin/python bench/data.py             # ~1-2 min on 2 CPU cores
    /work/main/.venv/bin/python bench/data.py --quick     # smoke mode, a few seconds of measuring

Data: the mini corpus when it is complete under data/mini (`python run.py experiment=make_mini`), else small
fixture datasets written to a temporary folder on the real schemas (GR1 v2.0 with modality.json, DROID v3.0 with two
cameras, human v3.0 with its hand sidecar; tests/fixtures/dataset_factories.py).

1. Loader: batches/s delivered at batch 16 by `train_dataloader()` in-process and with worker processes, each batch
   finished by the on-device geometry (`make_geometry`, here on the CPU); per-sample time split into video decode
   (+ resize), the other reads (state/action rows, joint vectors, hand meshes), collate and the geometry.
2. Step stand-in: one fixed training-step workload on the same batches, a small conv net over every image (start
   and goal, every view) plus a point MLP over every cloud, forward + backward + AdamW step. Ratio = loader
   batches/s x step seconds (goal >= 3: the loader is idle two thirds of the time). On this machine workers and the
   step share the same few cores, so the end-to-end rate (loader + step together) is reported as well.
3. Video: frames/s of random-access (t, t+k) pairs through `LeRobotSource.get_video_frames` (seek to the keyframe
   before t, decode to t+k) vs decoding each pair's episode from its first frame up to t+k (the naive reader).

Prints a table and writes bench/results/data.json.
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
from torch import nn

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
    sys.path.insert(0, str(REPO / "tests"))
    from fixtures.dataset_factories import make_droid_v30, make_gr1_v20, make_human_v30

    make_gr1_v20(tmp / "gr1", episodes=6, length=60, image_hw=(128, 128))
    make_droid_v30(tmp / "droid", episodes=6, length=60, image_hw=(128, 128))
    make_human_v30(tmp / "human", episodes=6, length=60, image_hw=(128, 128))
    return {
        "gr1": {"embodiment": "gr1_fourier", "root": str(tmp / "gr1"), "cameras": {"ego_view": 0}},
        "droid": {"embodiment": "robotiq_2f85", "root": str(tmp / "droid"),
                  "cameras": {"observation.images.exterior_1_left": 0, "observation.images.wrist_left": 1}},
        "human": {"embodiment": "human_hand", "root": str(tmp / "human"), "cameras": {"observation.images.ego": 0}},
    }


def make_dm(sources: dict, workers: int, n_points: int, image: int):
    from gala_exp.data.datamodule import GalaDataModule
    from gala_exp.geometry.augment import PairAugment

    return GalaDataModule(sources, num_views=2, image_size=(image, image), num_points=n_points, batch_size=BATCH,
                          num_workers=workers, min_val_episodes=1, augment=PairAugment(), seed=0,
                          weighting="uniform")


# ----------------------------------------------------------------------------------------------------- step
class StepStandIn(nn.Module):
    """A fixed per-batch workload: conv net over every image (the channel plan of the project's conv_small visual
    encoder: four stride-2 3x3 stages 32-64-128-128) + point MLP over every cloud -> scalar loss."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(3, 32, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(64, 128, 3, stride=2, padding=1), nn.GELU(),
            nn.Conv2d(128, 128, 3, stride=2, padding=1), nn.GELU(),
            nn.AdaptiveAvgPool2d(1), nn.Flatten(), nn.Linear(128, 128),
        )
        self.points = nn.Sequential(nn.Linear(3, 64), nn.GELU(), nn.Linear(64, 128), nn.GELU(), nn.Linear(128, 128))
        self.head = nn.Linear(256, 1)

    def forward(self, batch: dict) -> torch.Tensor:
        img = batch["image"]  # (B, 2, V, 3, H, W) uint8
        B = img.shape[0]
        x = self.conv(img.flatten(0, 2).float().div_(255.0)).view(B, -1, 128).mean(1)
        p = self.points(batch["points"]).amax(dim=-2)  # (B, 2, 2, 128)
        m = batch["points_mask"][..., None].float()
        p = (p * m).sum((1, 2)) / m.sum((1, 2)).clamp_min(1.0)
        return self.head(torch.cat([x, p], -1)).pow(2).mean()


def step_seconds(batches: list[dict], repeats: int) -> float:
    torch.manual_seed(0)
    net = StepStandIn()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)

    def step(b):
        opt.zero_grad(set_to_none=True)
        net(b).backward()
        opt.step()

    step(batches[0])  # warm-up
    t0 = time.perf_counter()
    for i in range(repeats):
        step(batches[i % len(batches)])
    return (time.perf_counter() - t0) / repeats


# ----------------------------------------------------------------------------------------------------- loader
def loader_rate(dm, n_batches: int) -> tuple[float, list[dict]]:
    """Batches/s of train_dataloader() + make_geometry, after the first batch (worker start-up, model builds)."""
    loader = dm.train_dataloader()
    it = iter(loader)
    out = [dm.make_geometry(next(it), train=True)]
    t0 = time.perf_counter()
    for _ in range(n_batches):
        out.append(dm.make_geometry(next(it), train=True))
    rate = n_batches / (time.perf_counter() - t0)
    del it
    return rate, out


def breakdown(dm, n_samples: int) -> dict:
    """Per-sample milliseconds: decode (video + resize), other reads, collate, geometry (per sample of a batch)."""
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
    for s, ep, t, g in ids:  # the video part alone, same pairs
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
    return {"decode_ms": 1e3 * decode / n_samples, "read_other_ms": 1e3 * max(total - decode, 0.0) / n_samples,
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
    from gala_exp.data.lerobot import open_dataset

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
    ap.add_argument("--workers", type=int, default=2, help="DataLoader workers for the multi-process rate")
    ap.add_argument("--points", type=int, default=1024)
    ap.add_argument("--image", type=int, default=96)
    args = ap.parse_args()
    n_batches, n_samples, n_pairs, repeats = (4, 32, 10, 3) if args.quick else (25, 160, 60, 15)

    tmp = None
    sources = mini_sources(Path(args.mini_root))
    corpus = "mini"
    if sources is None:
        tmp = tempfile.TemporaryDirectory(prefix="gala_bench_data_")
        sources = fixture_sources(Path(tmp.name))
        corpus = "fixture"

    dm0 = make_dm(sources, 0, args.points, args.image)
    dm0.setup()
    rate0, batches = loader_rate(dm0, n_batches)
    dmw = make_dm(sources, args.workers, args.points, args.image)
    dmw.setup()
    ratew, _ = loader_rate(dmw, n_batches)
    parts = breakdown(dm0, n_samples)
    step = step_seconds(batches, repeats)

    # end to end: the worker loader and the step together, as training runs
    net = StepStandIn()
    opt = torch.optim.AdamW(net.parameters(), lr=1e-4)
    it = iter(dmw.train_dataloader())
    dmw.make_geometry(next(it), train=True)
    t0 = time.perf_counter()
    for _ in range(n_batches):
        b = dmw.make_geometry(next(it), train=True)
        opt.zero_grad(set_to_none=True)
        net(b).backward()
        opt.step()
    e2e = n_batches / (time.perf_counter() - t0)
    del it
    video = video_rates(dm0, n_pairs)

    result = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "torch": torch.__version__,
                    "torch_threads": torch.get_num_threads(), "device": "cpu"},
        "corpus": corpus,
        "sources": list(dm0.source_names),
        "settings": {"batch_size": BATCH, "num_points": args.points, "image_size": [args.image, args.image],
                     "num_views": 2, "workers": args.workers, "quick": args.quick},
        "loader": {"batches_per_s_in_process": rate0, f"batches_per_s_{args.workers}_workers": ratew,
                   "per_sample_ms": parts},
        "step_standin_s": step,
        "ratio_loader_over_step": {"in_process": rate0 * step, f"{args.workers}_workers": ratew * step,
                                   "goal": 3.0},
        "end_to_end_steps_per_s": e2e,
        "step_alone_steps_per_s": 1.0 / step,
        "video": video,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(result, indent=2) + "\n")

    print(f"data benchmark ({corpus} corpus: {', '.join(dm0.source_names)}; batch {BATCH}, N={args.points}, "
          f"{args.image}x{args.image}, 2 views; {os.cpu_count()} CPUs)")
    rows = [
        ("loader, in process", f"{rate0:7.2f} batches/s", f"ratio {rate0 * step:5.2f} x step"),
        (f"loader, {args.workers} workers", f"{ratew:7.2f} batches/s", f"ratio {ratew * step:5.2f} x step (goal >= 3)"),
        ("step stand-in alone", f"{1 / step:7.2f} steps/s", f"{1e3 * step:.1f} ms/step"),
        ("loader + step together", f"{e2e:7.2f} steps/s", ""),
    ]
    for name, a, b in rows:
        print(f"  {name:<26}{a:<22}{b}")
    print("  per sample (ms):  " + "  ".join(f"{k[:-3]} {v:.2f}" for k, v in parts.items()))
    print(f"  {'video (t, t+k) pairs':<26}{'random access':>14}{'from start':>12}{'speedup':>9}")
    for name, v in video.items():
        print(f"  {name:<26}{v['random_access_fps']:>10.0f} f/s{v['from_start_fps']:>8.0f} f/s"
              f"{v['speedup']:>8.1f}x")
    print(f"wrote {RESULTS.relative_to(REPO)}")
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
