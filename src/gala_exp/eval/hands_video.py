"""Hand reconstruction from video against ground truth: a human-video dataset whose hand sidecar holds the true
hands (the mini corpus's human source renders the procedural hand from known poses), reconstructed from its frames
alone (`gala_exp.hands.landmarks`), scored per hand and frame.

    python -m gala_exp.eval.hands_video data/mini/human --out DIR [--stride 3] [--episodes 36]
    python -m gala_exp.eval.hands_video data/mini/human --skip-measure --dataset-out data/mini_video/human

Routes (each a labelled *reading* of App. A-a's WiLoR step, which needs weights this machine cannot have):
  ``lift``        MediaPipe's metric landmarks translated onto its image landmarks (its own hand size), then the
                  hand model fitted to those 3D points (`hands.fit.fit_hand`);
  ``reproject``   the hand model fitted to MediaPipe's *image* landmarks (reprojection error), started from the
                  ``lift`` fit, at the hand model's own size — which is the renderer's here: that flatters it, say
                  so beside its numbers (a known size would fix the depth of a rigid palm; from one 128-px view the
                  fit trades depth for palm tilt and finger flexion instead — measured, docs/results.md §6).

Per route: detection rate (hands found among the frames' true hands, and the hand slot right: the nearer true
wrist in the image), keypoint error (mm, camera frame, per joint group), the same after aligning the wrists (the
hand's shape, what eq. 16's palm frame sees), the Chamfer distance (App. E-a's convention: the sum of the two mean
squared nearest-neighbour distances, mm²) between 1,024 points sampled from the reconstructed and the true mesh,
each in its own palm frame (eq. 16: what stage 1 reads) — and the landmarker's and the fit's time per frame.
Writes ``hands_vs_truth.{json,md}`` and ``contact_sheet.png`` (true keypoints green, reconstructed red, on the frames).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from gala_exp.batch import SIDES

__all__ = ["GROUPS", "main", "measure", "score"]

#: joint groups of the OpenPose hand (wrist 0; per finger base to tip)
GROUPS = {"wrist": [0], "knuckles (CMC/MCP)": [1, 5, 9, 13, 17], "middle joints": [2, 3, 6, 7, 10, 11, 14, 15, 18, 19],
          "fingertips": [4, 8, 12, 16, 20]}


def _palm(keypoints: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points of each hand in its own palm frame (eq. 16, from its keypoints)."""
    from gala_exp.geometry.hand import palm_frame

    R, origin, _ = palm_frame(torch.as_tensor(keypoints, dtype=torch.float64))
    p = torch.as_tensor(points, dtype=torch.float64)
    return ((p - origin[:, None]) @ R).numpy()  # R's columns are the palm axes


def score(pred_kp, true_kp, found, true_valid, *, pred_mesh=None, true_mesh=None, faces_pred=None, faces_true=None,
          n_points: int = 1024, seed: int = 0) -> dict:
    """Scores of reconstructed hands against true ones: (T, 2, 21, 3) keypoints, (T, 2) found / valid masks,
    optional (T, 2, V, 3) meshes and their faces (module docstring)."""
    pred_kp, true_kp = np.asarray(pred_kp, np.float64), np.asarray(true_kp, np.float64)
    found, true_valid = np.asarray(found, bool), np.asarray(true_valid, bool)
    both = found & true_valid
    out: dict = {"true_hands": int(true_valid.sum()), "found": int(both.sum()),
                 "detection_rate": float(both.sum() / max(1, true_valid.sum())),
                 "false_hands": int((found & ~true_valid).sum())}
    if not both.any():
        return out
    err = np.linalg.norm(pred_kp - true_kp, axis=-1)[both] * 1000  # (n, 21) mm
    rel = np.linalg.norm((pred_kp - pred_kp[..., :1, :]) - (true_kp - true_kp[..., :1, :]), axis=-1)[both] * 1000
    out["keypoint_mm"] = {g: {"median": float(np.median(err[:, i])), "mean": float(err[:, i].mean())}
                          for g, i in GROUPS.items()}
    out["keypoint_mm"]["all"] = {"median": float(np.median(err)), "mean": float(err.mean())}
    out["wrist_aligned_mm"] = {g: {"median": float(np.median(rel[:, i])), "mean": float(rel[:, i].mean())}
                               for g, i in GROUPS.items() if g != "wrist"}
    out["wrist_aligned_mm"]["all"] = {"median": float(np.median(rel[:, 1:])), "mean": float(rel[:, 1:].mean())}
    dz = (pred_kp[..., 0, 2] - true_kp[..., 0, 2])[both] * 1000
    out["depth_error_mm"] = {"median": float(np.median(np.abs(dz))), "median_signed": float(np.median(dz))}
    if pred_mesh is not None and true_mesh is not None:
        from gala_exp.geometry.chamfer import chamfer_distance
        from gala_exp.geometry.mesh_sampling import sample_surface

        g = torch.Generator().manual_seed(seed)
        pm = torch.as_tensor(np.asarray(pred_mesh)[both], dtype=torch.float32)
        tm = torch.as_tensor(np.asarray(true_mesh)[both], dtype=torch.float32)
        a = sample_surface(pm, torch.as_tensor(np.asarray(faces_pred), dtype=torch.long), n_points, generator=g)
        b = sample_surface(tm, torch.as_tensor(np.asarray(faces_true), dtype=torch.long), n_points, generator=g)
        a = torch.as_tensor(_palm(pred_kp[both], a.numpy()))
        b = torch.as_tensor(_palm(true_kp[both], b.numpy()))
        cd = chamfer_distance(a * 1000, b * 1000, reduction="none").numpy()  # mm²
        out["chamfer_palm_mm2"] = {"median": float(np.median(cd)), "mean": float(cd.mean())}
        # the scale of it: the true hand against itself sampled again (the floor), and against another frame's
        # true hand of the same side (a reconstruction that knew nothing of this frame)
        b2 = torch.as_tensor(_palm(true_kp[both], sample_surface(tm, torch.as_tensor(np.asarray(faces_true),
                                                                                  dtype=torch.long), n_points,
                                                                  generator=g).numpy()))
        floor = chamfer_distance(b2 * 1000, b * 1000, reduction="none").numpy()
        side = np.nonzero(both)[1]
        other = np.arange(len(side))
        for h in (0, 1):  # each hand against the next found hand of its side (a cyclic shift within the side)
            idx = np.nonzero(side == h)[0]
            other[idx] = np.roll(idx, 1)
        shuffled = chamfer_distance(b[other] * 1000, b * 1000, reduction="none").numpy()
        out["chamfer_palm_mm2"].update(floor_resampled=float(np.median(floor)),
                                       another_frame=float(np.median(shuffled)))
    return out


def _project(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(..., 3) camera-frame points -> (..., 2) pixels; absent hands (zeros) give non-finite values, never read."""
    uvw = points @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return uvw[..., :2] / uvw[..., 2:3]


def _slot_right(image_uv: np.ndarray, found: np.ndarray, true_kp: np.ndarray, true_valid: np.ndarray,
                K: np.ndarray) -> dict:
    """Among frames with both true hands and a found hand in a slot: how often the found wrist is nearer its own
    slot's true wrist in the image than the other hand's."""
    uv = _project(true_kp[..., 0, :], K)  # (T, 2, 2) true wrists
    out = {}
    for h, side in enumerate(SIDES):
        m = found[:, h] & true_valid.all(1)
        if not m.any():
            continue
        same = np.linalg.norm(image_uv[m, h, 0, :2] - uv[m, h], axis=-1)
        other = np.linalg.norm(image_uv[m, h, 0, :2] - uv[m, 1 - h], axis=-1)
        out[side] = float((same < other).mean())
    return out


def _image_error(image_uv, found, true_kp, true_valid, K) -> dict:
    """The landmarker's image landmarks against the true keypoints' projections: median pixels per joint group."""
    m = found & true_valid
    if not m.any():
        return {}
    err = np.linalg.norm(image_uv[..., :2] - _project(true_kp, K), axis=-1)[m]
    out = {g: float(np.median(err[:, i])) for g, i in GROUPS.items()}
    out["thumb"] = float(np.median(err[:, 1:5]))
    out["all"] = float(np.median(err))
    return out


def measure(root: str | Path, *, K: np.ndarray, stride: int = 3, episodes: int | None = None,
            estimator=None) -> tuple[dict, dict]:
    """Run the routes over a dataset with a true hand sidecar (module docstring). Returns (results, arrays)."""
    from tqdm import tqdm

    from gala_exp.embodiments.procedural_hand import ProceduralHand
    from gala_exp.hands.fit import palm_size
    from gala_exp.hands.landmarks import ROUTES, MediaPipeHands, fit_landmarks
    from gala_exp.lerobot import open_dataset
    from gala_exp.lerobot.hands import HandSidecar

    reader = open_dataset(str(root))
    key = reader.video_keys[0]
    truth = HandSidecar(str(root))
    estimator = estimator or MediaPipeHands()
    n_ep = reader.num_episodes if episodes is None else min(int(episodes), reader.num_episodes)
    frames, tk, tv, tm, where = [], [], [], [], []
    for e in range(n_ep):
        n = reader.episode(e).length
        idx = np.arange(0, n, stride)
        frames.append(reader.get_video_frames(e, idx, key))
        f = truth.frames(e, idx)
        tk.append(f["keypoints"]), tv.append(f["valid"]), tm.append(f["vertices"])
        where += [(e, int(i)) for i in idx]
    frames = np.concatenate(frames)
    true_kp, true_valid, true_mesh = np.concatenate(tk), np.concatenate(tv), np.concatenate(tm)
    T = len(frames)

    t0 = time.perf_counter()
    lm = estimator(frames)
    landmark_s = time.perf_counter() - t0
    results: dict = {"dataset": str(root), "frames": T, "stride": stride, "episodes": n_ep,
                     "landmarker": type(estimator).__name__, "landmarker_ms_per_frame": 1000 * landmark_s / T,
                     "slot_right": _slot_right(lm.image, lm.detected, true_kp, true_valid, K),
                     "image_px": _image_error(lm.image, lm.detected, true_kp, true_valid, K), "routes": {}}
    arrays = {"frames": frames, "where": np.array(where), "true_kp": true_kp, "true_valid": true_valid}
    for route in tqdm(ROUTES, desc="fit", leave=False):
        t0 = time.perf_counter()
        fit = fit_landmarks(lm, K, route=route, scale=1.0)  # reproject: at the model's (here the renderer's) size
        fit_s = time.perf_counter() - t0
        good = fit["valid"]
        r = score(fit["keypoints"], true_kp, good, true_valid, pred_mesh=fit["vertices"], true_mesh=true_mesh,
                  faces_pred=fit["faces"], faces_true=truth.faces)
        r["fit_ms_per_hand"] = 1000 * fit_s / max(1, good.sum())
        results["routes"][route] = r
        arrays[f"{route}_kp"] = fit["keypoints"]
        arrays[f"{route}_found"] = good
    results["model_palm_size_m"] = {s: float(palm_size(torch.as_tensor(ProceduralHand(s).keypoints(
        ProceduralHand(s).rest_pose())))) for s in SIDES}
    return results, arrays


def _markdown(res: dict) -> str:
    lines = [f"# Hands from video against the truth: {res['dataset']}", "",
             f"{res['frames']} frames (every {res['stride']}th of {res['episodes']} episodes); landmarker "
             f"{res['landmarker']}: {res['landmarker_ms_per_frame']:.1f} ms per frame; the found hand in its right "
             f"slot (nearer its own true wrist): {', '.join(f'{k} {v:.2f}' for k, v in res['slot_right'].items())}; "
             "its image landmarks against the true keypoints' projections, median px: "
             f"{', '.join(f'{k} {v:.1f}' for k, v in res['image_px'].items())}.",
             "", "| route | detection | keypoints, median mm (wrist / knuckles / middle / tips / all) | wrist-aligned, "
             "median mm (all) | wrist depth, median mm (signed) | Chamfer in the palm frame, median mm² | fit ms "
             "per hand |",
             "|---|---|---|---|---|---|---|"]
    for name, r in res["routes"].items():
        if "keypoint_mm" not in r:
            lines.append(f"| {name} | {r['found']}/{r['true_hands']} | | | | | |")
            continue
        k = r["keypoint_mm"]
        groups = " / ".join(f"{k[g]['median']:.1f}" for g in (*GROUPS, "all"))
        lines.append(f"| {name} | {r['found']}/{r['true_hands']} = {r['detection_rate']:.2f} | {groups} | "
                     f"{r['wrist_aligned_mm']['all']['median']:.1f} | {r['depth_error_mm']['median']:.1f} "
                     f"({r['depth_error_mm']['median_signed']:+.1f}) | "
                     f"{r.get('chamfer_palm_mm2', {}).get('median', float('nan')):.1f} | {r['fit_ms_per_hand']:.1f} |")
    c = next((r["chamfer_palm_mm2"] for r in res["routes"].values() if "chamfer_palm_mm2" in r), None)
    if c is not None:
        lines += ["", f"Chamfer's scale: the true hand against itself sampled again {c['floor_resampled']:.1f} mm², "
                      f"against another frame's true hand of the same side {c['another_frame']:.1f} mm² (medians)."]
    return "\n".join(lines) + "\n"


def contact_sheet(arrays: dict, path: Path, *, route: str = "reproject", K: np.ndarray, n: int = 12,
                  seed: int = 0) -> Path:
    """Frames with the true keypoints (green) and the route's reconstructed ones (red) projected on them."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    frames, tv = arrays["frames"], arrays["true_valid"]
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(frames), size=min(n, len(frames)), replace=False))
    cols = 4
    rows = int(np.ceil(len(pick) / cols))
    fig = Figure(figsize=(3 * cols, 3.2 * rows), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    bones = [(0, 1), (1, 2), (2, 3), (3, 4)] + [(0, b) for b in (5, 9, 13, 17)] + \
        [(b + i, b + i + 1) for b in (5, 9, 13, 17) for i in range(3)]

    def draw(ax, kp, color):
        uv = _project(kp, K)
        for a, b in bones:
            ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=color, lw=1)

    H, W = frames.shape[1:3]
    for ax, t in zip(axes, pick):
        ax.imshow(frames[t])
        for h in range(2):
            if tv[t, h]:
                draw(ax, arrays["true_kp"][t, h], "lime")
            if arrays[f"{route}_found"][t, h]:
                draw(ax, arrays[f"{route}_kp"][t, h], "red")
        ax.set_xlim(-0.5, W - 0.5)  # keypoints outside the frame are cut, every panel the frame's size
        ax.set_ylim(H - 0.5, -0.5)
        e, i = arrays["where"][t]
        ax.set_title(f"episode {e} frame {i}", fontsize=8)
        ax.set_axis_off()
    for ax in axes[len(pick):]:
        ax.set_axis_off()
    fig.suptitle(f"true hands (green) vs reconstructed from the video (red, route {route})", fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    from gala_exp.hands.landmarks import ROUTES

    p = argparse.ArgumentParser(prog="python -m gala_exp.eval.hands_video", description=__doc__.split("\n")[0])
    p.add_argument("root", help="a human-video LeRobot dataset with its true hand sidecar (data/mini/human)")
    p.add_argument("--out", default=None, help="where the measurement's json, md and contact sheet go")
    p.add_argument("--stride", type=int, default=3, help="every n-th frame")
    p.add_argument("--episodes", type=int, default=None)
    p.add_argument("--fovy", type=float, default=None, help="the camera's vertical field of view, degrees "
                                                            "(default: the mini corpus's human camera)")
    p.add_argument("--dataset-out", default=None,
                   help="also write the dataset again here with the hands reconstructed from every frame "
                        "(prepare.video_hands.reconstruct_dataset; resumable): what the probe reads to measure "
                        "stage 1 on reconstructed instead of true hands")
    p.add_argument("--route", default="lift", choices=ROUTES,
                   help="the --dataset-out reconstruction's route (hands.landmarks)")
    p.add_argument("--skip-measure", action="store_true", help="only write --dataset-out")
    args = p.parse_args(argv)
    if args.skip_measure and not args.dataset_out:
        p.error("--skip-measure needs --dataset-out")
    if not args.skip_measure and not args.out:
        p.error("the measurement needs --out")
    from gala_exp.lerobot import open_dataset

    reader = open_dataset(args.root)
    H, W = reader.features[reader.video_keys[0]]["shape"][:2]
    if args.fovy is None:
        from gala_exp.synth.mini.scenes import human_scene

        with human_scene((H, W)) as s:
            K = s.intrinsics(next(iter(s.cameras)))
    else:
        f = 0.5 * H / np.tan(np.radians(args.fovy) / 2)
        K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
    if not args.skip_measure:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        res, arrays = measure(args.root, K=K, stride=args.stride, episodes=args.episodes)
        res["K"] = K.tolist()
        (out / "hands_vs_truth.json").write_text(json.dumps(res, indent=2))
        (out / "hands_vs_truth.md").write_text(_markdown(res))
        contact_sheet(arrays, out / "contact_sheet.png", K=K)
        print(_markdown(res))
    if args.dataset_out:
        from gala_exp.prepare.video_hands import reconstruct_dataset

        made = reconstruct_dataset(args.root, args.dataset_out, K, reconstructor={
            "_target_": "gala_exp.hands.landmarks.LandmarkReconstructor", "route": args.route})
        print(f"{args.dataset_out}: {made['totals']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
