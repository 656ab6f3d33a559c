"""App. C's protocol on fake envs with known success timing: chunking of 16, OR-accumulated success, max_steps
and the 720 cap, a raising env recorded as failed, resume after a kill, parallel = serial, the Wilson interval."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from fake_envs import FakeEnvFactory, FakeGR1Env

from gala_exp.policies.base import ConstantPolicy, RandomPolicy
from gala_exp.contracts.rollout import run_episode
from gala_exp.eval.rollout import evaluate, load_records, wilson_interval

LIMITS = {"left_arm": [-1, 1], "right_arm": [-1, 1], "left_hand": [0, 1.5], "right_hand": [0, 1.5],
          "waist": [-0.5, 0.5]}


class CountingPolicy(ConstantPolicy):
    def __init__(self):
        super().__init__()
        self.resets = 0

    def reset(self, seed=None):
        self.resets += 1


@pytest.mark.parametrize("k, steps, chunks", [(1, 16, 1), (16, 16, 1), (17, 32, 2), (20, 32, 2), (None, 40, 3)])
def test_chunks_of_16_executed_whole_success_or_accumulated(k, steps, chunks):
    env, policy = FakeGR1Env(success_step=k), CountingPolicy()
    rec, _ = run_episode(env, policy, task="t", episode=0, seed=0, max_steps=40)
    # success is True at step k only; the chunk holding it runs to its end, then the episode stops
    assert (rec.steps, rec.chunks, rec.success, rec.success_step) == (steps, chunks, k is not None, k)
    assert policy.calls == chunks and len(env.actions) == steps


def test_run_episode_binds_an_in_process_policy_before_reset():
    """A policy with bind_env (the scripted experts read privileged state) is bound to the episode's env first."""
    calls = []

    class Bound(ConstantPolicy):
        def bind_env(self, env):
            calls.append(("bind", env))

        def reset(self, seed=None):
            calls.append(("reset", seed))

    class Env(FakeGR1Env):
        def reset(self, *, seed=None, options=None):
            calls.append(("env.reset", seed))
            return super().reset(seed=seed, options=options)

    env = Env(success_step=3)
    rec, _ = run_episode(env, Bound(), task="t", episode=0, seed=0, max_steps=32)
    assert [c[0] for c in calls] == ["bind", "env.reset", "reset"] and calls[0][1] is env and rec.success


def test_max_steps_cap_and_termination():
    rec, frames = run_episode(FakeGR1Env(), ConstantPolicy(), task="t", episode=0, seed=0, video_key="video.ego_view")
    assert (rec.steps, rec.chunks, rec.success) == (720, 45, False)  # App. C: at most 720 env steps = 45 chunks
    assert len(frames) == 721  # the reset frame, then one per step
    rec, _ = run_episode(FakeGR1Env(success_step=730), ConstantPolicy(), task="t", episode=0, seed=0)
    assert rec.steps == 720 and not rec.success  # success after the cap does not count
    rec, _ = run_episode(FakeGR1Env(success_step=5, terminate_on_success=True), ConstantPolicy(), task="t",
                         episode=0, seed=0)
    assert (rec.steps, rec.success) == (5, True)  # a terminated env is never stepped again


def read(out):
    return sorted(({k: v for k, v in r.items() if k not in ("seconds", "video")} for r in
                   load_records(out / "episodes.jsonl")), key=lambda r: (r["task"], r["episode"]))


def test_evaluate_outputs_and_a_raising_env(tmp_path):
    factory = FakeEnvFactory({"boom": {"raise_on_step": 20, "success_step": None}, "late": {"success_step": 40}}, success_step=3)
    m = evaluate(ConstantPolicy(), ["ok", "boom", "late"], episodes=3, max_steps=32, seed=0, env_factory=factory,
                 out_dir=tmp_path, progress=False)
    assert m["success_rate/ok"] == 1.0 and m["success_rate/boom"] == 0.0 and m["success_rate/late"] == 0.0
    assert m["success_rate_mean"] == pytest.approx(1 / 3) and m["episodes"] == 9 and m["errors"] == 3
    assert m["successes"] == 3  # the "ok" task's three: what a sweep's pooled interval counts
    recs = read(tmp_path)
    boom = [r for r in recs if r["task"] == "boom"]
    assert all("physics blew up at step 20" in r["error"] and not r["success"] for r in boom)
    rows = {r["task"]: r for r in csv.DictReader((tmp_path / "per_task.csv").open())}
    assert rows["ok"]["n"] == "3" and float(rows["ok"]["wilson95_low"]) == pytest.approx(wilson_interval(3, 3)[0])
    md = (tmp_path / "per_task.md").read_text()
    assert "| ok | 3 | 1.000 |" in md and "**mean**" in md
    assert json.loads((tmp_path / "metrics.json").read_text())["metrics"]["success_rate_mean"] == pytest.approx(1 / 3)
    assert (tmp_path / "success.png").stat().st_size > 5000
    videos = sorted(p.name for p in (tmp_path / "videos").rglob("*.mp4"))
    assert videos == ["ep000_failure_pick_the_can_from_the_plate_and_place_it_in_the_bowl.mp4",
                      "ep000_success_pick_the_can_from_the_plate_and_place_it_in_the_bowl.mp4"]  # late, ok (boom: none)


def test_resume_after_a_kill(tmp_path):
    factory = FakeEnvFactory(success_step="seeded")
    policy = RandomPolicy(LIMITS, seed=0)
    full = evaluate(policy, ["a", "b"], episodes=4, max_steps=64, seed=5, env_factory=factory,
                    out_dir=tmp_path / "full", videos_per_task=0, progress=False)
    # a killed run: 3 episodes recorded, the 4th torn mid-line
    killed = tmp_path / "killed"
    killed.mkdir()
    lines = (tmp_path / "full" / "episodes.jsonl").read_bytes().splitlines(keepends=True)
    (killed / "episodes.jsonl").write_bytes(b"".join(lines[:3]) + lines[3][:25])
    (killed / "eval_config.json").write_text((tmp_path / "full" / "eval_config.json").read_text())
    counting = CountingPolicy()
    evaluate(counting, ["a", "b"], episodes=4, max_steps=64, seed=5, env_factory=factory, out_dir=killed,
             videos_per_task=0, progress=False)
    assert counting.resets == 5  # only the 8 - 3 missing episodes ran
    assert len(load_records(killed / "episodes.jsonl")) == 8  # the torn line was cut, nothing duplicated
    again = evaluate(counting, ["a", "b"], episodes=4, max_steps=64, seed=5, env_factory=factory, out_dir=killed,
                     videos_per_task=0, progress=False)
    assert counting.resets == 5 and again["episodes"] == full["episodes"] == 8  # complete: nothing re-run
    with pytest.raises(ValueError, match="another protocol"):
        evaluate(counting, ["a"], episodes=1, max_steps=99, seed=5, env_factory=factory, out_dir=killed)


def test_parallel_workers_equal_serial(tmp_path):
    factory = FakeEnvFactory({"c": {"raise_on_step": 7}}, success_step="seeded")
    kw = dict(episodes=3, max_steps=96, seed=11, env_factory=factory, videos_per_task=0, progress=False)
    serial = evaluate(RandomPolicy(LIMITS, seed=2), ["a", "b", "c"], out_dir=tmp_path / "s", workers=0, **kw)
    parallel = evaluate(RandomPolicy(LIMITS, seed=2), ["a", "b", "c"], out_dir=tmp_path / "p", workers=2, **kw)
    assert read(tmp_path / "s") == read(tmp_path / "p")
    assert serial == parallel
    assert 0 < serial["success_rate/a"] + serial["success_rate/b"] < 2  # the seeded env mixes outcomes


def test_wilson_interval_closed_form():
    z = 1.959963984540054
    for n in (1, 5, 50):
        assert wilson_interval(0, n) == pytest.approx((0.0, z * z / (n + z * z)))  # k = 0: [0, z²/(n+z²)]
        assert wilson_interval(n, n) == pytest.approx((n / (n + z * z), 1.0))
    from scipy.stats import binomtest

    for k, n in ((1, 5), (17, 50), (25, 50)):
        ci = binomtest(k, n).proportion_ci(0.95, method="wilson")
        assert wilson_interval(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)
    lo, hi = wilson_interval(25, 50)
    assert lo + hi == pytest.approx(1.0) and math.isclose(wilson_interval(0, 0)[1], 1.0)


class LazyFrameEnv(FakeGR1Env):
    """Records which steps rendered; skip_next_frame drops the next step's frame, as the embedded suite does."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.skip, self.rendered = False, []

    def skip_next_frame(self):
        self.skip = True

    def _obs(self):
        obs = super()._obs()
        if self.skip:
            del obs["video.ego_view"]
        else:
            self.rendered.append(self.t)
        self.skip = False
        return obs


class FrameCheckingPolicy(ConstantPolicy):
    def __init__(self):
        super().__init__()
        self.seen = []

    def get_action(self, observation):
        self.seen.append("video.ego_view" in observation)
        return super().get_action(observation)


def test_frames_are_rendered_only_where_the_policy_looks_unless_recording():
    env, policy = LazyFrameEnv(success_step=None), FrameCheckingPolicy()
    rec, frames = run_episode(env, policy, task="t", episode=0, seed=0, max_steps=40)
    assert rec.steps == 40 and rec.chunks == 3 and all(policy.seen) and len(policy.seen) == 3
    assert env.rendered == [0, 16, 32]  # the reset frame and the last step of each queried chunk
    env = LazyFrameEnv(success_step=None)
    rec, frames = run_episode(env, FrameCheckingPolicy(), task="t", episode=0, seed=0, max_steps=40,
                              video_key="video.ego_view")
    assert env.rendered == list(range(41)) and len(frames) == 41  # a recorded episode has every frame


def test_workers_die_with_their_parent(tmp_path):
    """A killed evaluation (or demo run) leaves no worker behind: SIGKILL the parent, its pool worker follows."""
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    import pytest

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG is Linux's")
    pidfile = tmp_path / "worker.pid"
    script = textwrap.dedent(f"""
        import os, time, multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        from gala_exp.contracts.rollout import die_with_parent
        def job():
            open({str(pidfile)!r}, "w").write(str(os.getpid()))
            time.sleep(120)
        if __name__ == "__main__":
            with ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=die_with_parent) as pool:
                pool.submit(job).result()
    """)
    (tmp_path / "parent.py").write_text(script)  # a file: spawned children re-import the job from it
    parent = subprocess.Popen([sys.executable, str(tmp_path / "parent.py")], env={**os.environ})
    deadline = time.time() + 60
    while not (pidfile.exists() and pidfile.read_text()) and time.time() < deadline:
        assert parent.poll() is None, "the parent script died"
        time.sleep(0.1)
    worker = int(pidfile.read_text())
    parent.send_signal(signal.SIGKILL)
    parent.wait(10)
    for _ in range(100):
        try:
            os.kill(worker, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    os.kill(worker, signal.SIGKILL)
    raise AssertionError("the worker outlived its killed parent")


@pytest.mark.parametrize("initializer", ["gala_exp.eval.rollout:_init_worker", "gala_exp.synth.sim_demos:_init"])
def test_episode_workers_run_torch_on_one_thread_though_their_initargs_import_it(initializer, tmp_path):
    """The evaluator's and the demonstration maker's worker initialisers, in a spawned pool whose initargs (a
    torch tensor here, a policy factory in use) import torch before the initialiser runs: the worker's torch has one
    intra-op thread, where the parent has at least two (so without the initialiser's call it would have two)."""
    import os
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(f"""
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor
        import importlib, torch
        def job():
            import os, torch
            return torch.get_num_threads(), os.environ.get("OMP_NUM_THREADS")
        def bare():
            import torch
            return torch.get_num_threads()
        if __name__ == "__main__":
            torch.set_num_threads(2)
            mod, name = {initializer!r}.split(":")
            init = getattr(importlib.import_module(mod), name)
            ctx = mp.get_context("spawn")
            args = (None, torch.zeros(1), None) if name == "_init" else (None, torch.zeros(1), {{}})
            with ProcessPoolExecutor(1, mp_context=ctx, initializer=init, initargs=args) as pool:
                print("WORKER", *pool.submit(job).result())
            with ProcessPoolExecutor(1, mp_context=ctx, initializer=print, initargs=(torch.zeros(1),)) as pool:
                print("BARE", pool.submit(bare).result())
    """)
    (tmp_path / "parent.py").write_text(script)
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    out = subprocess.run([sys.executable, str(tmp_path / "parent.py")], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.splitlines() if line.startswith(("WORKER", "BARE")))
    threads, omp = lines["WORKER"].split()
    assert (int(threads), omp) == (1, "1")
    if (os.cpu_count() or 1) >= 2:  # the control: a pool without the initialiser keeps torch's per-core pool
        assert int(lines["BARE"]) >= 2


def test_videos_of_every_episode_carry_the_instruction_and_the_outcome(tmp_path):
    """videos_per_task=-1 records every episode; each frame gets a caption bar (instruction; step and outcome: green
    from the success step on, red on a failed episode's last frame), small frames enlarged to fit the text."""
    import av

    from gala_exp.eval.rollout import captioned

    frames = [np.full((16, 16, 3), 40 * i, np.uint8) for i in range(5)]
    ok = captioned(frames, "pick the can", success_step=3)
    assert len(ok) == 5 and ok[0].shape == (16 * 16 + 30, 256, 3)  # one line of instruction, one of outcome
    assert np.array_equal(ok[2][:256, :256], np.full((256, 256, 3), 80, np.uint8))  # the picture itself untouched

    def green(img):
        bar = img[256:].reshape(-1, 3).astype(int)
        return bool(np.any((bar[:, 1] > 100) & (bar[:, 0] < 60) & (bar[:, 2] < 60)))

    def red(img):
        bar = img[256:].reshape(-1, 3).astype(int)
        return bool(np.any((bar[:, 0] > 150) & (bar[:, 1] < 60) & (bar[:, 2] < 60)))

    assert [green(f) for f in ok] == [False, False, False, True, True]
    bad = captioned(frames, "pick the can", success_step=None)
    assert [red(f) for f in bad] == [False] * 4 + [True] and not any(green(f) for f in bad)
    assert not np.array_equal(ok[0][256:], captioned(frames, "open the drawer", 3)[0][256:])  # the text is drawn

    factory = FakeEnvFactory(success_step="seeded")
    evaluate(ConstantPolicy(), ["a"], episodes=3, max_steps=48, env_factory=factory, out_dir=tmp_path,
             videos_per_task=-1, progress=False)
    recs = [json.loads(line) for line in (tmp_path / "episodes.jsonl").read_text().splitlines()]
    assert len(recs) == 3 and all(r["video"] for r in recs)
    with av.open(recs[0]["video"]) as c:
        s = c.streams.video[0]
        assert (s.codec_context.width, s.codec_context.height) == (256, 256 + 44)  # its instruction: two lines
