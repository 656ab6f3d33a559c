"""Scripted demonstrations written as LeRobot v2.0 GR00T data (gala_exp.synth.sim_demos), on a fake replayable env
with a privileged expert of known success rate: only successes kept (the first ones in attempt order), the
RoboCasa-GR1 schema of tests/artifacts/reference (44-d layout, modality.json, annotation columns as task indices),
frames replayed from the saved simulator states, deterministic per seed (serial = parallel), resumable, checked."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from fake_envs import FakeExpert, FakeSimEnv, FakeSimEnvFactory
from gala_exp.synth.sample_datasets import reference_dir

from gala_exp.synth.sim_demos import (MODALITY_GROUPS, PARTS, WAIST_PREFIX, Rollout, digest, from_44, make_demos,
                                     rollout)
from gala_exp.contracts.rollout import episode_seed
from gala_exp.envs.adapter import state_44

REFERENCE = reference_dir() / "gr1_tabletop_v2.0_meta"
TASKS = ["suite/TaskA", "suite/TaskB"]


def run(root, **kw):
    args = dict(env_factory=FakeSimEnvFactory(render=False), render_factory=FakeSimEnvFactory(image_size=16),
                expert=FakeExpert(), episodes_per_task=3, seed=0, max_steps=64, image_size=16, progress=False)
    return make_demos(TASKS, root, **{**args, **kw})


def expected_kept(task, n=3, seed=0, reach=0.85):
    """Brute force: the first n attempts whose goal (the env's own seeded draw) the expert can reach."""
    out, a = [], 0
    while len(out) < n:
        env = FakeSimEnv(render=False)
        env.reset(seed=episode_seed(seed, "demos/" + task, a))
        if env.goal <= reach + 0.005:
            out.append(a)
        a += 1
    return out


def test_the_44_d_layout_is_robocasas():
    ref = json.loads((REFERENCE / "modality.json").read_text())
    assert {k: (v["start"], v["end"]) for k, v in ref["state"].items()} == MODALITY_GROUPS
    assert {k: (v["start"], v["end"]) for k, v in ref["action"].items()} == MODALITY_GROUPS
    parts = {f"state.{p}": np.arange(b - a) + 10 * i for i, (p, (a, b)) in
             enumerate((p, MODALITY_GROUPS[p]) for p in PARTS)}
    v = state_44(parts, prefix="state.")
    assert v[0:7].tolist() == list(range(7)) and v[41:44].tolist() == [40, 41, 42]  # left_arm, waist (5th part)
    assert not v[13:22].any() and not v[35:41].any()  # legs and neck stay zero
    back = from_44(v, "state.")
    assert all(np.array_equal(back[k], parts[k]) for k in parts)
    with pytest.raises(ValueError, match=r"state.waist must have shape \(3,\)"):
        state_44({**parts, "state.waist": np.zeros(2)}, prefix="state.")
    with pytest.raises(ValueError, match="state.left_arm is not finite"):
        state_44({**parts, "state.left_arm": np.full(7, np.nan)}, prefix="state.")


def test_demos_keep_the_first_successes_in_the_robocasa_schema(tmp_path):
    out = run(tmp_path)
    ref_info = json.loads((REFERENCE / "info.json").read_text())
    for task in TASKS:
        root = tmp_path / task.rsplit("/", 1)[-1]
        info = json.loads((root / "meta/info.json").read_text())
        assert info["codebase_version"] == "v2.0" and info["fps"] == 20.0 and info["total_episodes"] == 3
        for key in ("observation.state", "action", "annotation.human.action.task_description",
                    "annotation.human.validity", "next.reward", "next.done", "task_index", "index"):
            assert info["features"][key]["dtype"] == ref_info["features"][key]["dtype"], key
            assert info["features"][key]["shape"] == ref_info["features"][key]["shape"], key
        assert info["features"]["observation.images.ego_view"]["shape"][:2] == [16, 16]
        assert info["data_path"] == ref_info["data_path"] and info["video_path"] == ref_info["video_path"]
        modality = json.loads((root / "meta/modality.json").read_text())
        ref_mod = json.loads((REFERENCE / "modality.json").read_text())
        assert modality["state"] == ref_mod["state"] and modality["video"] == ref_mod["video"]
        assert set(modality["annotation"]) == set(ref_mod["annotation"]) | {"human.coarse_action"}
        tasks = {json.loads(line)["task_index"]: json.loads(line)["task"]
                 for line in (root / "meta/tasks.jsonl").read_text().splitlines()}
        kept = json.loads((root / "meta/sim_demos.json").read_text())["kept_attempts"]
        assert kept == expected_kept(task)
        for ep, attempt in enumerate(kept):
            t = pq.read_table(root / f"data/chunk-000/episode_{ep:06d}.parquet").to_pydict()
            instruction = tasks[t["annotation.human.action.task_description"][0]]
            assert instruction == f"move the left shoulder for {task}"
            assert {tasks[i] for i in t["annotation.human.validity"]} == {"valid"}
            assert {tasks[i] for i in t["annotation.human.coarse_action"]} == {WAIST_PREFIX + instruction}
            state, action = np.array(t["observation.state"]), np.array(t["action"])
            # the episode is the expert's rollout from that attempt's layout, replayed independently here
            env = FakeSimEnv(render=False)
            env.reset(seed=episode_seed(0, "demos/" + task, attempt))
            assert np.allclose(action[:, 0], env.goal) and state[0, 0] == 0.0
            for k in range(len(action)):  # state k+1 = state k moved halfway to action k
                if k + 1 < len(action):
                    assert np.allclose(state[k + 1], state[k] + 0.5 * (action[k] - state[k]))
            assert abs(state[-1, 0] + 0.5 * (action[-1, 0] - state[-1, 0]) - env.goal) < 0.01  # succeeded
            assert t["next.done"][-1] and not any(t["next.done"][:-1]) and t["next.reward"][-1] == 1.0
            # the privileged environment state of every frame: the fake's goal, then zeros
            env_state = np.array(t["observation.environment_state"])
            assert env_state.shape == (len(action), 6)
            np.testing.assert_array_equal(env_state, np.tile([env.goal, 0, 0, 0, 0, 0], (len(action), 1)))
        assert info["features"]["observation.environment_state"]["shape"] == [6]
        assert out["tasks"][task]["episodes"] == 3 and out["tasks"][task]["successes"] >= 3


def test_frames_are_replayed_from_the_saved_states(tmp_path):
    """The writer's video, decoded, is the live rollout's ego view (the fake's picture of its state)."""
    from gala_exp.lerobot.video import ContainerCache  # noqa: F401  (PyAV present)
    import av

    run(tmp_path, episodes_per_task=1)
    root = tmp_path / "TaskA"
    kept = json.loads((root / "meta/sim_demos.json").read_text())["kept_attempts"]
    env = FakeSimEnv(image_size=16)
    obs, _ = env.reset(seed=episode_seed(0, "demos/suite/TaskA", kept[0]))
    expert = FakeExpert()
    expert.bind_env(env)
    live = [obs["video.ego_view"]]
    chunk = expert.get_action(obs)
    for i in range(16):
        obs, _, term, _, _ = env.step({k: v[i] for k, v in chunk.items()})
        if term:
            break
        live.append(obs["video.ego_view"])
    with av.open(str(root / "videos/chunk-000/observation.images.ego_view/episode_000000.mp4")) as c:
        decoded = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(decoded) == len(live)
    err = np.abs(np.stack(decoded).astype(float) - np.stack(live).astype(float)).mean(axis=(1, 2, 3))
    assert err.max() < 6.0, err  # lossy h264 of flat colours: a few levels, not a different frame


def test_same_seed_same_data_serial_equals_parallel_other_seed_differs(tmp_path):
    run(tmp_path / "a")
    run(tmp_path / "b", workers=2)
    run(tmp_path / "c", seed=1)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert digest(tmp_path / "a") != digest(tmp_path / "c")


def test_resume_reruns_only_what_is_missing(tmp_path):
    run(tmp_path)
    before = digest(tmp_path)
    prog = tmp_path / ".progress" / "TaskB"
    attempts = sorted(prog.glob("attempt_*.npz"))
    mtimes = {p: p.stat().st_mtime_ns for p in attempts}
    # a kill in phase 1 of TaskB: its last attempt and its dataset lost; TaskA complete
    attempts[-1].unlink()
    import shutil

    shutil.rmtree(tmp_path / "TaskB")
    a_info = (tmp_path / "TaskA" / "meta/info.json").stat().st_mtime_ns
    expert = FakeExpert()
    run(tmp_path, expert=expert)
    assert digest(tmp_path) == before
    assert (tmp_path / "TaskA" / "meta/info.json").stat().st_mtime_ns == a_info  # not rewritten
    assert all(p.stat().st_mtime_ns == m for p, m in mtimes.items() if p != attempts[-1])  # not rerun
    assert attempts[-1].exists()  # the lost one was
    # phase 1 ran once more (one attempt), in this process: a handful of chunk queries, not a whole task's
    assert 0 < expert.calls <= 2
    with pytest.raises(ValueError, match="other settings"):
        run(tmp_path, max_steps=32)


def test_failures_are_recorded_and_a_low_success_quota_warns(tmp_path, caplog):
    out = run(tmp_path, expert=FakeExpert(reach=0.35), max_attempts_per_task=4, episodes_per_task=3)
    for task in TASKS:
        f = out["tasks"][task]
        assert f["attempts"] == 4 and f["episodes"] < 3
    assert "demonstrations after 4 attempts" in caplog.text
    r = Rollout.load(sorted((tmp_path / ".progress" / "TaskA").glob("*.npz"))[0])
    assert r.seed == episode_seed(0, "demos/suite/TaskA", 0)


def test_a_policy_without_privileged_access_is_refused():
    from gala_exp.policies.base import ConstantPolicy

    with pytest.raises(TypeError, match="bind_env"):
        rollout(FakeSimEnv(render=False), ConstantPolicy(), task="t", attempt=0, seed=0)
