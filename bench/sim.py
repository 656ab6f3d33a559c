"""Embedded GR-1 tabletop suite benchmarks (robosuite 1.5.2 + MuJoCo on CPU; gala_exp.envs).

    python bench/sim.py            # full run: a 720-step episode with and without rendering
    python bench/sim.py --quick    # smoke mode: 64 steps, extrapolated to 720

1. env build: ``GR1TabletopEnv(task)`` (robosuite model + MuJoCo compile), first in the process and a second one.
2. reset: ``reset(seed)`` without and with the ego camera (robosuite's reset + 5 settle steps + the first frame).
3. env step: the scripted expert's recorded actions of one episode replayed, steps/s without rendering and with a
   128 x 128 (and 256 x 256) ego frame per step; the bare physics (MuJoCo ``mj_step`` x the substeps of one control
   step) as the floor, so the ratio shows robosuite's controller/Python overhead; the same replay through
   robosuite's own ``step`` (``fast_control=False``) beside the suite's fast control step (the same states, bit for
   bit: tests/sim/test_fast_control.py).
4. one 720-step episode (App. C's cap): measured, or in --quick extrapolated from the steps measured.
5. the expert: one whole episode with its IK planning vs the same actions replayed (the expert's own cost).
6. the ego render with the robot's shipped visual meshes against the decimated ones (scene.VISUAL_MAX_FACES), in
   the same run, and the mean pixel difference between the two frames of one state.

Prints a table and writes bench/results/sim.json. Timings on a shared 2-core machine are pessimistic: the load
average before/after is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

from gala_exp.envs.gr1_tabletop import GR1TabletopEnv
from gala_exp.envs.experts import ScriptedExpert
from gala_exp.contracts.rollout import run_episode

RESULTS = Path(__file__).resolve().parent / "results" / "sim.json"
TASK = "gala_sim/PnPCanFromPlateToBin"


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def record_expert(env: GR1TabletopEnv, seed: int) -> tuple[list[dict], float, int, bool]:
    """One expert episode; returns its per-step actions, its wall time, steps and success."""
    actions: list[dict] = []
    step = env.step

    def recording_step(a):
        actions.append({k: np.array(v) for k, v in a.items()})
        return step(a)

    env.step = recording_step
    try:
        (rec, _), seconds = timed(lambda: run_episode(env, ScriptedExpert(), task=env.task, episode=0, seed=seed))
    finally:
        del env.step
    return actions, seconds, rec.steps, rec.success


def replay(env: GR1TabletopEnv, actions: list[dict], n: int, seed: int) -> float:
    """Seconds per env step replaying ``actions`` (cycled, resetting at the end of each pass) for n steps."""
    env.reset(seed=seed)
    total, done = 0.0, 0
    while done < n:
        for a in actions:
            if done >= n:
                break
            t0 = time.perf_counter()
            _, _, term, trunc, _ = env.step(a)
            total += time.perf_counter() - t0
            done += 1
            if term or trunc:
                env.reset(seed=seed)
                break
    return total / n


def physics_floor(env: GR1TabletopEnv, n: int) -> float:
    """Seconds of bare MuJoCo physics per control step (mj_step x substeps), on a copy of the state."""
    import mujoco

    m = env.scene.sim.model._model
    d = mujoco.MjData(m)
    d.qpos[:] = env.scene.sim.data._data.qpos
    substeps = round(env.scene.control_timestep / env.scene.model_timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        for _ in range(substeps):
            mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / n


def server_round_trip(obs: dict, n: int) -> dict:
    """Median and 95th-percentile seconds of one ``get_action`` through the policy server on loopback (a constant
    policy: the protocol's cost, not a model's), and the same call in-process."""
    import threading

    from gala_exp.policies.base import ConstantPolicy
    from gala_exp.policies.server import PolicyClient, PolicyServer

    policy = ConstantPolicy()
    server = PolicyServer(policy, port=0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    client = PolicyClient(port=server.port, timeout_ms=20000)
    try:
        client.get_action(obs)
        wire = [timed(lambda: client.get_action(obs))[1] for _ in range(n)]
        local = [timed(lambda: policy.get_action(obs))[1] for _ in range(n)]
    finally:
        client.kill_server()
        client.close()
        thread.join(10)
    return {"median_s": float(np.median(wire)), "p95_s": float(np.percentile(wire, 95)),
            "in_process_median_s": float(np.median(local)), "n": n}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="64 steps per measurement, extrapolated to 720")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    n = 64 if args.quick else 720
    load_before = os.getloadavg()
    res: dict = {"quick": args.quick, "task": TASK,
                 "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                             "mujoco_gl": os.environ["MUJOCO_GL"]}}

    env, res["build_first_s"] = timed(lambda: GR1TabletopEnv(TASK, render=False))
    env_r, res["build_second_s"] = timed(lambda: GR1TabletopEnv(TASK, render=True, image_size=128))
    res["reset_s"] = float(np.median([timed(lambda s=s: env.reset(seed=s))[1] for s in range(3)]))
    obs_r, _ = env_r.reset(seed=0)  # the first render makes the GL context
    res["reset_render_s"] = float(np.median([timed(lambda s=s: env_r.reset(seed=s))[1] for s in range(3)]))

    actions, res["expert_episode_s"], res["expert_steps"], res["expert_success"] = record_expert(env, args.seed)
    res["step_s"] = replay(env, actions, n, args.seed)
    env_slow = GR1TabletopEnv(TASK, render=False, fast_control=False)
    res["step_robosuite_s"] = replay(env_slow, actions, n, args.seed)
    env_slow.close()
    res["step_render128_s"] = replay(env_r, actions, min(n, 160), args.seed)
    res["render128_s"] = float(np.median([timed(env_r.render_ego)[1] for _ in range(20)]))
    env_r.close()
    env_ship = GR1TabletopEnv(TASK, render=True, image_size=128, visual_max_faces=None)
    env_ship.reset(seed=0)
    env_ship.render_ego()
    res["render128_shipped_meshes_s"] = float(np.median([timed(env_ship.render_ego)[1] for _ in range(20)]))
    env_r2 = GR1TabletopEnv(TASK, render=True, image_size=128)
    env_r2.reset(seed=0)
    res["decimated_vs_shipped_mean_abs_pixel"] = float(np.abs(env_r2.render_ego().astype(np.int16)
                                                              - env_ship.render_ego().astype(np.int16)).mean())
    env_r2.close()
    env_ship.close()
    env_256 = GR1TabletopEnv(TASK, render=True, image_size=256)
    env_256.reset(seed=0)
    res["render256_s"] = float(np.median([timed(env_256.render_ego)[1] for _ in range(10)]))
    env_256.close()
    res["physics_floor_s"] = physics_floor(env, min(n, 200))
    res["server"] = server_round_trip(obs_r, 50 if args.quick else 300)
    res["expert_replay_s"] = res["step_s"] * res["expert_steps"]
    res["episode720_s"] = 720 * res["step_s"]
    res["episode720_render128_s"] = 720 * res["step_render128_s"]
    env.close()
    res["machine"]["loadavg_1min_before_after"] = [load_before[0], os.getloadavg()[0]]

    rows = [
        ("env build, first in the process", f"{res['build_first_s']:.1f} s", "robosuite model + MuJoCo compile"),
        ("env build, second (render=True)", f"{res['build_second_s']:.1f} s", ""),
        ("reset (render=False)", f"{res['reset_s'] * 1e3:.0f} ms", "placement + 5 settle steps"),
        ("reset (render=True, 128)", f"{res['reset_render_s'] * 1e3:.0f} ms", "+ the first frame"),
        ("env step, no rendering", f"{1 / res['step_s']:.1f} steps/s",
         f"{res['step_s'] * 1e3:.1f} ms; {res['step_s'] / res['physics_floor_s']:.1f}x the bare physics "
         f"({res['physics_floor_s'] * 1e3:.1f} ms)"),
        ("env step, robosuite's own step", f"{1 / res['step_robosuite_s']:.1f} steps/s",
         f"{res['step_robosuite_s'] * 1e3:.1f} ms: the fast control step is {res['step_robosuite_s'] / res['step_s']:.2f}x "
         "faster (the same states, bit for bit)"),
        ("env step + 128x128 ego frame", f"{1 / res['step_render128_s']:.1f} steps/s",
         f"{res['step_render128_s'] / res['step_s']:.1f}x the no-render step"),
        ("one ego render, 128x128 / 256x256", f"{res['render128_s'] * 1e3:.0f} / {res['render256_s'] * 1e3:.0f} ms",
         f"{res['render256_s'] / res['render128_s']:.1f}x for 4x the pixels (EGL / llvmpipe)"),
        ("one ego render 128x128, shipped meshes", f"{res['render128_shipped_meshes_s'] * 1e3:.0f} ms",
         f"{res['render128_shipped_meshes_s'] / res['render128_s']:.2f}x the decimated scene's (visual meshes <= "
         f"1,000 faces); mean |pixel difference| {res['decimated_vs_shipped_mean_abs_pixel']:.2f} / 255"),
        ("720-step episode, no rendering", f"{res['episode720_s']:.1f} s", "extrapolated" if args.quick else ""),
        ("720-step episode, 128x128 frames", f"{res['episode720_render128_s']:.1f} s", "from the steps/s above"),
        (f"expert episode ({res['expert_steps']} steps, success={res['expert_success']})",
         f"{res['expert_episode_s']:.1f} s",
         f"{res['expert_episode_s'] / res['expert_replay_s']:.1f}x its actions replayed (IK planning cost)"),
        ("policy server round trip, 128x128 obs", f"{res['server']['median_s'] * 1e3:.2f} ms",
         f"p95 {res['server']['p95_s'] * 1e3:.2f} ms; in-process {res['server']['in_process_median_s'] * 1e3:.3f} ms; "
         f"once per 16 env steps"),
    ]
    w = max(len(r[0]) for r in rows)
    print(f"{'benchmark':<{w}}  {'result':>18}  ratio / notes")
    for name, value, note in rows:
        print(f"{name:<{w}}  {value:>18}  {note}")
    print(f"load average (1 min) before/after: {load_before[0]:.2f} / {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} CPUs (timings are pessimistic above ~1 on a 2-CPU machine)")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(res, indent=2) + "\n")
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
