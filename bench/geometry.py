"""Geometry benchmarks: batched torch paths against the naive per-frame ones (App. A).

    python bench/geometry.py            # full run, ~1-2 min on 2 CPU cores
    python bench/geometry.py --quick    # smoke mode, a few seconds

1. human hand clouds: canonicalize + area-weighted sampling of 1,000 frames of a 778-vertex / 1538-face mesh with
   21 keypoints, batched (the compiled CPU sampler), vs per frame numpy canonicalisation +
   ``trimesh.sample.sample_surface`` (goal >= 10x on one thread), and the torch path other devices run.
2. chamfer: forward + backward at B=64, N=M=1024, chunked ``chamfer_distance`` vs dense ``torch.cdist``; time and
   peak memory (the analytic size of the largest intermediate, and the max-RSS growth of a fresh subprocess); and
   against one ``bmm`` of (B, N, 3) x (B, 3, M), the FLOPs of its pairwise terms.
3. robot end-effector clouds: batched ``EndEffector.point_cloud`` for 1,000 configurations vs (a) per frame FK +
   trimesh sampling of every posed link (the naive path), (b) the same pytorch-kinematics FK one frame at a time,
   (c) MuJoCo's mj_kinematics one frame at a time with the whole bank posed and N drawn, (d) the careful per-frame
   path: MuJoCo's kinematics, the same stratified draw, only the N drawn points posed; the batched path (compiled
   FK and posing on the CPU) with ``draw="stratified"`` (goal: >= 10x the careful path and >= 50k frames/s on one
   thread) and (e) with the default ``draw="uniform"`` (a top-k over M uniform keys, the zoo entries' stream, then
   the N kept points posed); and both draws' torch paths (what other devices and a graph run) — single-core
   frames/s, the FK's share. Skipped with a message when ``gala_exp.embodiments`` is not available.

Prints a table and writes bench/results/geometry.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import trimesh

from gala_exp.geometry import canonicalize, chamfer_distance, sample_surface

RESULTS = Path(__file__).resolve().parent / "results" / "geometry.json"
N_POINTS = 1024


def timeit(fn, repeats: int, warmup: bool = True) -> float:
    """Median wall time of ``repeats`` calls (after one untimed warm-up call unless ``warmup`` is False)."""
    if warmup:
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


# --- 1. human hand clouds ----------------------------------------------------------------------------------------


def hand_like_mesh() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A mitten-shaped, wrist-open tube with MANO's counts (778 vertices, 1538 faces), plus 21 rest keypoints.

    A disk-topology mesh with b boundary vertices has F = 2V - b - 2 faces, so MANO's 778/1538 means a 16-vertex
    wrist opening: 48 rings of 16 vertices, a pole closing the fingertip end (769 / 1520), then 9 faces split in
    three (+1 vertex, +2 faces each).
    """
    rings, seg = 48, 16
    ys = np.linspace(0.0, 0.18, rings)  # metres, wrist to fingertips
    ang = np.linspace(0, 2 * np.pi, seg, endpoint=False)
    taper = 1.0 - 0.5 * (ys / ys[-1]) ** 4  # rounded towards the tips
    verts = [
        np.stack((0.042 * t * np.cos(ang), np.full(seg, y), 0.014 * t * np.sin(ang)), axis=1)
        for y, t in zip(ys, taper)
    ]
    verts = np.concatenate(verts + [np.array([[0.0, 0.19, 0.0]])])
    faces = []
    for r in range(rings - 1):
        for s in range(seg):
            a, b = r * seg + s, r * seg + (s + 1) % seg
            faces += [(a, b, b + seg), (a, b + seg, a + seg)]
    pole = len(verts) - 1
    top = (rings - 1) * seg
    faces += [(top + s, top + (s + 1) % seg, pole) for s in range(seg)]
    faces = [list(f) for f in faces]
    verts = list(verts)
    for k in range(9):  # split faces spread over the palm
        f = faces[100 + 150 * k]
        c = len(verts)
        verts.append(np.mean([verts[i] for i in f], axis=0))
        a, b, d = f
        faces[100 + 150 * k] = [a, b, c]
        faces += [[b, d, c], [d, a, c]]
    verts, faces = np.array(verts), np.array(faces, dtype=np.int64)
    mesh = trimesh.Trimesh(verts, faces, process=False)
    assert (len(mesh.vertices), len(mesh.faces)) == (778, 1538) and mesh.is_winding_consistent

    kp = np.zeros((21, 3))
    kp[1:5] = [(0.02, 0.02, 0.0), (0.035, 0.04, 0.0), (0.045, 0.06, 0.0), (0.05, 0.08, 0.0)]  # thumb
    for finger, x in enumerate((0.027, 0.009, -0.009, -0.027)):  # index .. pinky MCP row
        for j in range(4):
            kp[5 + 4 * finger + j] = (x, 0.09 + 0.03 * j, 0.0)
    return verts, faces, kp


def pose_frames(verts: np.ndarray, kp: np.ndarray, frames: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame deformation (a curl growing towards the fingertips) and a random rigid motion; float32."""
    rng = np.random.default_rng(seed)
    pts = np.concatenate((verts, kp))[None].repeat(frames, 0)  # (F, 778 + 21, 3)
    curl = rng.uniform(0.0, 1.2, frames)[:, None]
    theta = curl * (pts[..., 1] / 0.19) ** 2
    y, z = pts[..., 1].copy(), pts[..., 2].copy()
    pts[..., 1] = y * np.cos(theta) - z * np.sin(theta)
    pts[..., 2] = y * np.sin(theta) + z * np.cos(theta)
    q, r = np.linalg.qr(rng.normal(size=(frames, 3, 3)))
    q *= np.sign(np.diagonal(r, axis1=1, axis2=2))[:, None, :]
    q[np.linalg.det(q) < 0, :, 0] *= -1
    pts = pts @ q.transpose(0, 2, 1) + rng.normal(scale=0.3, size=(frames, 1, 3))
    return pts[:, :778].astype(np.float32), pts[:, 778:].astype(np.float32)


def palm_frame_numpy(kp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 15-16 for one hand, the way a per-frame script would write it."""

    def unit(v):
        return v / np.linalg.norm(v)

    y_t = unit(kp[[5, 9, 13, 17]].mean(0) - kp[0])
    x_t = unit(kp[5] - kp[17])
    z = unit(np.cross(x_t, y_t))
    x = unit(np.cross(y_t, z))
    y = unit(np.cross(z, x))
    return np.stack((x, y, z), axis=1), kp[0]


def bench_human(frames: int, repeats: int) -> dict:
    verts, faces, kp = hand_like_mesh()
    v, k = pose_frames(verts, kp, frames)
    faces_t = torch.from_numpy(faces)
    v_t, k_t = torch.from_numpy(v), torch.from_numpy(k)

    def naive(process: bool = False):
        rng = np.random.default_rng(0)
        out = []
        for i in range(frames):
            R, o = palm_frame_numpy(k[i])
            mesh = trimesh.Trimesh((v[i] - o) @ R, faces, process=process)
            out.append(trimesh.sample.sample_surface(mesh, N_POINTS, seed=rng)[0])
        return out

    def batched():
        gen = torch.Generator().manual_seed(0)
        return sample_surface(canonicalize(v_t, k_t), faces_t, N_POINTS, generator=gen)

    def batched_torch():
        from gala_exp.geometry import mesh_sampling

        mesh_sampling._COMPILED = False
        try:
            return batched()
        finally:
            mesh_sampling._COMPILED = True

    # The two paths agree in distribution; check one frame's cloud against the naive one by mean and extent.
    a, b = naive()[0], batched()[0].numpy()
    assert np.allclose(a.mean(0), b.mean(0), atol=5e-3) and np.allclose(np.ptp(a, 0), np.ptp(b, 0), atol=1e-2)

    # The naive path without trimesh's mesh processing (the fair baseline, used for the ratios) and with the
    # default Trimesh(...) constructor (process=True merges vertices etc. on every frame).
    t_naive = timeit(naive, max(1, repeats // 2), warmup=False)  # already warm: it ran once above
    t_naive_default = timeit(lambda: naive(process=True), max(1, repeats // 2), warmup=False)
    t_batched = timeit(batched, repeats)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        t_batched_1 = min(timeit(batched, repeats) for _ in range(3))  # the least disturbed of three medians
        t_torch_1 = timeit(batched_torch, repeats)
    finally:
        torch.set_num_threads(threads)
    return {
        "frames": frames, "vertices": 778, "faces": 1538, "points": N_POINTS, "torch_threads": threads,
        "naive_frames_per_s": frames / t_naive,
        "naive_process_true_frames_per_s": frames / t_naive_default,
        "batched_frames_per_s": frames / t_batched,
        "batched_1thread_frames_per_s": frames / t_batched_1,
        "torch_path_1thread_frames_per_s": frames / t_torch_1,
        "speedup": t_naive / t_batched,
        "speedup_1thread": t_naive / t_batched_1,
        "speedup_1thread_vs_process_true": t_naive_default / t_batched_1,
        "speedup_1thread_vs_torch_path": t_torch_1 / t_batched_1,
        "goal": 10.0,
    }


# --- 2. chamfer ---------------------------------------------------------------------------------------------------


def chamfer_worker(method: str, B: int, N: int, repeats: int, threads: int) -> None:
    """Runs in a fresh subprocess: prints JSON with the time and the max-RSS growth of one forward + backward."""
    torch.set_num_threads(threads)
    gen = torch.Generator().manual_seed(0)
    a = torch.randn(B, N, 3, generator=gen, requires_grad=True)
    b = torch.randn(B, N, 3, generator=gen)
    torch.randn(8, 8) @ torch.randn(8, 8)  # load kernels before the baseline

    def step():
        if method == "bmm":  # the arithmetic floor: one (B, N, 3) @ (B, 3, M) product, the pairwise terms' FLOPs
            with torch.no_grad():
                return float(torch.bmm(a, b.transpose(1, 2)).view(-1)[0])
        if method == "chunked":
            loss = chamfer_distance(a, b)
        else:
            d = torch.cdist(a, b).pow(2)
            loss = (d.min(dim=2).values.mean(1) + d.min(dim=1).values.mean(1)).mean()
        loss.backward()
        a.grad = None
        return loss.item()

    # Peak RSS growth of one step. Linux: reset the high-water mark to the current RSS (clear_refs 5), so that
    # transient peaks during imports do not hide the step's; elsewhere fall back to ru_maxrss.
    try:
        Path("/proc/self/clear_refs").write_text("5")
        rss0, how = _proc_status_kib("VmRSS"), "VmHWM - VmRSS"
    except OSError:
        rss0, how = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, "ru_maxrss"  # KiB on Linux
    value = step()
    rss1 = _proc_status_kib("VmHWM") if how.startswith("VmHWM") else resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    seconds = timeit(step, repeats)
    print(json.dumps({"method": method, "rss_delta_bytes": (rss1 - rss0) * 1024, "rss_measure": how,
                      "seconds": seconds, "value": value}))


def _proc_status_kib(field: str) -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise OSError(f"{field} not in /proc/self/status")


def bench_chamfer(B: int, N: int, repeats: int, chunk: int = 256) -> dict:
    out = {"B": B, "N": N, "M": N, "chunk_size": chunk, "dtype": "float32"}
    # Largest single intermediate: one (B, chunk, M) block vs cdist's full (B, N, M) matrix (its pow(2) copy and
    # the backward's gradient matrices are of the same size).
    out["analytic_peak_block_bytes"] = {"chunked": B * min(chunk, N) * N * 4, "cdist": B * N * N * 4}
    thread_counts = sorted({1, torch.get_num_threads()})
    for threads in thread_counts:
        for method in ("chunked", "cdist"):
            proc = subprocess.run(
                [sys.executable, __file__, "--_chamfer-worker", method, str(B), str(N), str(repeats), str(threads)],
                capture_output=True, text=True, check=True,
            )
            out[f"{method}_{threads}t"] = r = json.loads(proc.stdout.strip().splitlines()[-1])
        assert abs(r["value"] - out[f"chunked_{threads}t"]["value"]) < 1e-4 * abs(r["value"])
        out[f"speedup_{threads}t"] = out[f"cdist_{threads}t"]["seconds"] / out[f"chunked_{threads}t"]["seconds"]
        proc = subprocess.run(
            [sys.executable, __file__, "--_chamfer-worker", "bmm", str(B), str(N), str(repeats), str(threads)],
            capture_output=True, text=True, check=True,
        )
        out[f"bmm_{threads}t"] = json.loads(proc.stdout.strip().splitlines()[-1])
        out[f"vs_bmm_{threads}t"] = out[f"chunked_{threads}t"]["seconds"] / out[f"bmm_{threads}t"]["seconds"]
    out["threads"] = thread_counts
    # Memory does not depend on the thread count; report the single-thread processes.
    out["rss_ratio"] = out["cdist_1t"]["rss_delta_bytes"] / max(out["chunked_1t"]["rss_delta_bytes"], 1)
    return out


# --- 3. robot end-effector clouds ----------------------------------------------------------------------------------


def bench_robot(frames: int, repeats: int, embodiment: str = "gr1_fourier", side: str = "left") -> dict:
    try:
        from gala_exp.embodiments import get
    except ImportError as e:
        msg = f"skipped: gala_exp.embodiments is not importable yet ({e})"
        print(f"[robot] {msg}")
        return {"skipped": msg}
    try:
        ee = get(embodiment).end_effectors[side]
    except Exception as e:  # the registry is being written in parallel; report, do not crash the other sections
        msg = f"skipped: get({embodiment!r}).end_effectors[{side!r}] failed: {type(e).__name__}: {e}"
        print(f"[robot] {msg}")
        return {"skipped": msg}

    limits = torch.as_tensor(ee.joint_limits, dtype=torch.float32)
    lo = torch.where(torch.isfinite(limits[:, 0]), limits[:, 0], torch.full_like(limits[:, 0], -np.pi))
    hi = torch.where(torch.isfinite(limits[:, 1]), limits[:, 1], torch.full_like(limits[:, 1], np.pi))
    gen = torch.Generator().manual_seed(0)
    q = lo + (hi - lo) * torch.rand(frames, len(ee.joint_names), generator=gen)

    meshes = list(ee.link_meshes)
    areas = np.array([m.area if m is not None and len(m.faces) else 0.0 for m in meshes])
    # Points per link in proportion to area (largest remainder), N in total.
    share = N_POINTS * areas / areas.sum()
    counts = np.floor(share).astype(int)
    counts[np.argsort(share - counts)[::-1][: N_POINTS - counts.sum()]] += 1

    def naive():
        rng = np.random.default_rng(0)
        clouds = []
        for i in range(frames):
            T = ee.link_transforms(q[i : i + 1])[0].detach().cpu().numpy()  # (L, 4, 4)
            parts = []
            for m, T_l, n_l in zip(meshes, T, counts):
                if n_l == 0:
                    continue
                posed = m.copy()
                posed.apply_transform(T_l)
                parts.append(trimesh.sample.sample_surface(posed, int(n_l), seed=rng)[0])
            clouds.append(np.concatenate(parts))
        return clouds

    def batched():
        with torch.no_grad():
            return ee.point_cloud(q, generator=torch.Generator().manual_seed(0), draw="stratified")

    # The fair baselines a user would write: per-frame forward kinematics posing the *same* bank (no mesh
    # sampling per frame), (a) the same pytorch-kinematics code one frame at a time, (b) MuJoCo's own
    # mj_kinematics on the robosuite model, one frame at a time, posing the bank in numpy.
    def per_frame_torch():
        gen = torch.Generator().manual_seed(0)
        with torch.no_grad():
            return [ee.point_cloud(q[i : i + 1], generator=gen) for i in range(frames)]

    mj = _mujoco_bank_poser(ee, embodiment, side)

    def per_frame_mujoco_bank():
        """MuJoCo FK per frame, the whole 4N bank posed, then N of them drawn (the path before drawing first)."""
        rng = np.random.default_rng(0)
        out = []
        for i in range(frames):
            pts = mj(q[i].numpy().astype(np.float64))
            if len(pts) > N_POINTS:
                pts = pts[rng.choice(len(pts), N_POINTS, replace=False)]
            out.append(pts)
        return out

    draw_pose = _mujoco_draw_poser(ee, embodiment, side)

    def per_frame_mujoco():
        """The careful per-frame path: MuJoCo FK, the same stratified draw of N bank indices, only those posed."""
        rng = np.random.default_rng(0)
        return [draw_pose(q[i].numpy().astype(np.float64), rng) for i in range(frames)]

    def batched_before():
        """The default draw (the zoo entries' stream): a uniform subset (top-k of M uniform keys), the N kept
        points posed."""
        with torch.no_grad():
            return ee.point_cloud(q, generator=torch.Generator().manual_seed(0), draw="uniform")

    from gala_exp.geometry.mesh_sampling import resample

    def torch_stratified():
        """The torch path of the stratified draw (other devices, a graph): FK, indices, posing by coordinate planes."""
        with torch.no_grad():
            gen = torch.Generator().manual_seed(0)
            return ee.pose_bank_points(ee.link_transforms(q), ee.stratified_indices(frames, gen))

    def torch_uniform():
        """The torch path of the uniform draw: the whole bank posed, then the top-k subset gathered."""
        with torch.no_grad():
            return resample(ee.posed_bank(q), ee.n_points, generator=torch.Generator().manual_seed(0))

    cloud = batched()
    assert tuple(cloud.shape) == (frames, N_POINTS, 3), cloud.shape
    # the MuJoCo poser puts the bank where ee does (same bank, same frames): an independent check of the baseline
    with torch.no_grad():
        T = ee.link_transforms(q[:1])[0].double()
    ref = torch.cat([(ee.bank_points[ee.bank_links == l].double() @ T[l, :3, :3].T + T[l, :3, 3])
                     for l in range(ee.num_links)]).numpy()
    assert np.allclose(mj(q[0].numpy().astype(np.float64)), ref, atol=1e-5), "MuJoCo and ee disagree on the bank"
    # ... and the careful per-frame path draws points of that posed bank
    one = draw_pose(q[0].numpy().astype(np.float64), np.random.default_rng(0))
    assert one.shape == (N_POINTS, 3) and np.abs(one[:, None] - ref[None]).max(-1).min(1).max() < 1e-5
    t_naive = timeit(naive, 1, warmup=False)  # ~20 ms a frame: one pass is long enough to time
    t_torch1 = timeit(per_frame_torch, 1)
    t_mj_bank = timeit(per_frame_mujoco_bank, 1)
    t_mj1 = timeit(per_frame_mujoco, max(1, repeats // 2))
    t_batched = timeit(batched, repeats)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        t_one = min(timeit(batched, repeats) for _ in range(3))  # the least disturbed of three medians
        t_before = min(timeit(batched_before, repeats) for _ in range(3))
        t_torch_strat = min(timeit(torch_stratified, repeats) for _ in range(3))
        t_torch_uniform = timeit(torch_uniform, repeats)
        with torch.no_grad():
            t_fk = min(timeit(lambda: ee._kin.compiled(q - ee._ref), repeats) for _ in range(3))
            t_fk_torch = min(timeit(lambda: ee.link_transforms(q), repeats) for _ in range(3))
    finally:
        torch.set_num_threads(threads)
    return {
        "embodiment": embodiment, "side": side, "frames": frames, "joints": len(ee.joint_names),
        "links": len(ee.link_names), "points": N_POINTS, "bank_size": int(ee.bank_size),
        "torch_threads": threads,
        "naive_frames_per_s": frames / t_naive,
        "per_frame_fk_torch_frames_per_s": frames / t_torch1,
        "per_frame_fk_mujoco_frames_per_s": frames / t_mj1,
        "per_frame_fk_mujoco_whole_bank_frames_per_s": frames / t_mj_bank,
        "batched_frames_per_s": frames / t_batched,
        "batched_before_1core_frames_per_s": frames / t_before,
        "fk_1core_us_per_frame": t_fk / frames * 1e6,
        "fk_torch_1core_us_per_frame": t_fk_torch / frames * 1e6,
        "torch_stratified_1core_frames_per_s": frames / t_torch_strat,
        "torch_uniform_1core_frames_per_s": frames / t_torch_uniform,
        "batched_1core_frames_per_s": frames / t_one,
        "speedup": t_naive / t_batched,
        "speedup_1core": t_naive / t_one,
        "speedup_1core_vs_per_frame_fk_torch": t_torch1 / t_one,
        "speedup_1core_vs_per_frame_fk_mujoco": t_mj1 / t_one,
        "speedup_1core_vs_batched_before": t_before / t_one,
        "speedup_1core_vs_torch_stratified": t_torch_strat / t_one,
        "uniform_speedup_1core_vs_torch_uniform": t_torch_uniform / t_before,
        "goal_vs_careful": 10.0,
        "goal_frames_per_s": 50000.0,
    }


def _mujoco_link_poses(ee, embodiment: str, side: str):
    """q (J,) -> (R (L, 3, 3), p (L, 3)): every link of ``ee`` in its root frame, by MuJoCo's mj_kinematics on
    robosuite's own model of the hand. Joint and body names are the model's (ee.joint_names / link_names come from
    the same file)."""
    import mujoco

    from gala_exp.embodiments import get
    from gala_exp.embodiments.registry import robosuite_gripper_file

    emb = get(embodiment)
    model_file = emb.model_files[side] if hasattr(emb, "model_files") else None
    if model_file is None:
        from gala_exp.embodiments import fourier
        model_file = fourier.MODEL_FILES[side]
    model = mujoco.MjModel.from_xml_path(str(robosuite_gripper_file(model_file)))
    data = mujoco.MjData(model)
    qadr = np.array([model.jnt_qposadr[model.joint(n).id] for n in ee.joint_names])
    root = model.body(ee.root_link).id
    bodies = np.array([model.body(n).id for n in ee.link_names])

    def poses(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        R0, p0 = data.xmat[root].reshape(3, 3), data.xpos[root]
        return R0.T @ data.xmat[bodies].reshape(-1, 3, 3), (data.xpos[bodies] - p0) @ R0

    return poses


def _mujoco_bank_poser(ee, embodiment: str, side: str):
    """q (J,) -> the whole bank posed by MuJoCo's kinematics: (M, 3) in ee's root frame."""
    poses = _mujoco_link_poses(ee, embodiment, side)
    bank, links = ee.bank_points.double().numpy(), ee.bank_links.numpy()

    def pose(q: np.ndarray) -> np.ndarray:
        Rl, pl = poses(q)
        return np.einsum("mij,mj->mi", Rl[links], bank) + pl[links]

    return pose


def _mujoco_draw_poser(ee, embodiment: str, side: str):
    """(q (J,), rng) -> (N, 3): MuJoCo's kinematics, then ee's stratified draw (one of the k bank points of each
    stratum, from numpy's generator), and only the drawn points posed by their links' transforms."""
    poses = _mujoco_link_poses(ee, embodiment, side)
    bank, links = ee.bank_points.double().numpy(), ee.bank_links.numpy()
    k = ee.bank_size // ee.n_points
    base = np.arange(0, ee.bank_size, k)

    def pose(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        Rl, pl = poses(q)
        idx = base + rng.integers(0, k, len(base))
        lk = links[idx]
        return np.einsum("mij,mj->mi", Rl[lk], bank[idx]) + pl[lk]

    return pose


# --- main --------------------------------------------------------------------------------------------------------


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repeat: a smoke test")
    parser.add_argument("--_chamfer-worker", nargs=5, help=argparse.SUPPRESS)  # METHOD B N REPEATS THREADS
    args = parser.parse_args()
    if args._chamfer_worker:
        method, B, N, repeats, threads = args._chamfer_worker
        chamfer_worker(method, int(B), int(N), int(repeats), int(threads))
        return

    frames, repeats = (100, 1) if args.quick else (1000, 5)
    B, N = (8, 256) if args.quick else (64, 1024)
    load_before = os.getloadavg()
    results = {
        "quick": args.quick,
        "machine": {"platform": platform.platform(), "cpus": torch.get_num_threads(), "torch": torch.__version__,
                    "device": "cpu"},
    }
    results["human_hand"] = human = bench_human(frames, repeats)
    results["chamfer"] = ch = bench_chamfer(B, N, repeats)
    results["robot_end_effector"] = robot = bench_robot(frames, repeats)
    # Torch with every core collapses when another process holds one (OpenMP threads wait for each other), while
    # the naive paths are single-threaded: the 1-thread rows are the like-for-like ratios on a shared machine.
    results["machine"]["loadavg_1min_before_after"] = [load_before[0], os.getloadavg()[0]]

    rows = [
        ("human hand: naive per frame (numpy + trimesh)", f"{human['naive_frames_per_s']:.0f} frames/s",
         "Trimesh(process=False)"),
        ("human hand: naive, Trimesh(...) default process=True",
         f"{human['naive_process_true_frames_per_s']:.0f} frames/s", ""),
        ("human hand: batched canonicalize + sample_surface, 1 thread",
         f"{human['batched_1thread_frames_per_s']:.0f} frames/s",
         f"{human['speedup_1thread']:.1f}x (goal >= 10x); {human['speedup_1thread_vs_process_true']:.1f}x vs "
         "process=True"),
        ("human hand: the torch path (other devices'), 1 thread", f"{human['torch_path_1thread_frames_per_s']:.0f} "
         "frames/s", f"the compiled sampler is {human['speedup_1thread_vs_torch_path']:.1f}x it"),
        (f"human hand: batched, {human['torch_threads']} threads", f"{human['batched_frames_per_s']:.0f} frames/s",
         f"{human['speedup']:.1f}x"),
    ]
    for threads in ch["threads"]:
        c, d = ch[f"chunked_{threads}t"], ch[f"cdist_{threads}t"]
        rows += [
            (f"chamfer B={B} N=M={N} fwd+bwd, {threads} thread(s): torch.cdist", f"{d['seconds'] * 1e3:.0f} ms",
             f"largest tensor {ch['analytic_peak_block_bytes']['cdist'] / 2**20:.0f} MiB, "
             f"peak RSS +{d['rss_delta_bytes'] / 2**20:.0f} MiB"),
            (f"chamfer, {threads} thread(s): chunked (chunk {ch['chunk_size']})", f"{c['seconds'] * 1e3:.0f} ms",
             f"largest block <= {ch['analytic_peak_block_bytes']['chunked'] / 2**20:.0f} MiB, "
             f"peak RSS +{c['rss_delta_bytes'] / 2**20:.0f} MiB; {ch[f'speedup_{threads}t']:.1f}x faster"),
            (f"chamfer, {threads} thread(s): one bmm of its pairwise FLOPs (forward)",
             f"{ch[f'bmm_{threads}t']['seconds'] * 1e3:.0f} ms",
             f"the chunked forward + backward is {ch[f'vs_bmm_{threads}t']:.1f}x it (goal <= 3x)"),
        ]
    rows.append(("chamfer: peak RSS growth, cdist / chunked", f"{ch['rss_ratio']:.1f}x", ""))
    if "skipped" in robot:
        rows.append(("robot end effector", "skipped", robot["skipped"]))
    else:
        rows += [
            (f"robot {robot['embodiment']}/{robot['side']}: naive per frame (FK + trimesh)",
             f"{robot['naive_frames_per_s']:.0f} frames/s", ""),
            ("robot: per-frame FK (pytorch-kinematics) posing the same bank",
             f"{robot['per_frame_fk_torch_frames_per_s']:.0f} frames/s", "the fair baseline"),
            ("robot: per frame, MuJoCo FK, the whole bank posed, N drawn",
             f"{robot['per_frame_fk_mujoco_whole_bank_frames_per_s']:.0f} frames/s", ""),
            ("robot: per frame, MuJoCo FK, the same draw, only N posed",
             f"{robot['per_frame_fk_mujoco_frames_per_s']:.0f} frames/s", "the careful baseline"),
            ("robot: batched, draw='uniform' (the default: top-k of M keys, N posed), 1 core",
             f"{robot['batched_before_1core_frames_per_s']:.0f} frames/s",
             f"{robot['uniform_speedup_1core_vs_torch_uniform']:.1f}x its torch path (all M posed, then gathered: "
             f"{robot['torch_uniform_1core_frames_per_s']:.0f} frames/s)"),
            ("robot: batched, draw='stratified', torch path (other devices, a graph), 1 core",
             f"{robot['torch_stratified_1core_frames_per_s']:.0f} frames/s",
             f"FK in torch {robot['fk_torch_1core_us_per_frame']:.1f} us a frame"),
            ("robot: batched, draw='stratified', compiled, 1 core",
             f"{robot['batched_1core_frames_per_s']:.0f} frames/s",
             f"{robot['speedup_1core_vs_per_frame_fk_mujoco']:.1f}x the careful per-frame path (goal >= 10x; "
             f"{robot['batched_1core_frames_per_s'] / 1e3:.0f}k frames/s, goal >= 50k), "
             f"{robot['speedup_1core']:.0f}x naive, {robot['speedup_1core_vs_per_frame_fk_torch']:.0f}x per-frame FK "
             f"torch, {robot['speedup_1core_vs_torch_stratified']:.1f}x its torch path, "
             f"{robot['speedup_1core_vs_batched_before']:.1f}x uniform; FK "
             f"{robot['fk_1core_us_per_frame']:.1f} us of {1e6 / robot['batched_1core_frames_per_s']:.1f} us a frame"),
            (f"robot: batched, draw='stratified', {robot['torch_threads']} threads",
             f"{robot['batched_frames_per_s']:.0f} frames/s", f"{robot['speedup']:.1f}x"),
        ]
    w = max(len(r[0]) for r in rows)
    print(f"{'benchmark':<{w}}  {'result':>16}  ratio / notes")
    for name, value, note in rows:
        print(f"{name:<{w}}  {value:>16}  {note}")
    print(f"load average (1 min) before/after: {load_before[0]:.2f} / {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs; multi-thread rows are unreliable when it exceeds ~1 on a 2-CPU machine")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
