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


# ---------------------------------------------------------------------------------------------------- disturbed
def test_action_noise_is_piecewise_linear_between_gaussian_knots_starting_on_the_path():
    from scipy import stats

    from gala_exp.synth.sim_demos import ActionNoise

    noise = ActionNoise({"right_arm": 0.05, "waist": 0.02}, knot_steps=16)
    offs = [noise.offsets(s, 200) for s in range(400)]
    assert set(offs[0]) == {"action.right_arm", "action.waist"}  # only the named parts; hands never
    arm = np.stack([o["action.right_arm"] for o in offs])  # (400, 200, 7)
    assert arm.shape == (400, 200, 7) and np.all(arm[:, 0] == 0.0)  # each episode starts on the expert's path
    # linear in between: the midpoint of two knots is their mean, and the second difference vanishes off the knots
    assert np.allclose(arm[:, 24], 0.5 * (arm[:, 16] + arm[:, 32]), atol=1e-12)
    d2 = np.diff(arm, 2, axis=1)
    off_knot = np.array([(t + 1) % 16 != 0 for t in range(198)])
    assert np.abs(d2[:, off_knot]).max() < 1e-12
    # the knots are N(0, std^2), i.i.d. over joints and knots: a chi-square test of the variance per part
    for key, std in (("action.right_arm", 0.05), ("action.waist", 0.02)):
        k = np.stack([o[key] for o in offs])[:, 16::16].ravel() / std
        chi2 = float((k ** 2).sum())
        lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], k.size)
        assert lo < chi2 < hi, (key, chi2 / k.size)
        assert abs(k.mean()) < 5 / np.sqrt(k.size)
    # consecutive knots independent: their correlation is within a few standard errors of 0
    k = arm[:, 16::16, 0]
    r = np.corrcoef(k[:, :-1].ravel(), k[:, 1:].ravel())[0, 1]
    assert abs(r) < 5 / np.sqrt(k[:, :-1].size)
    # deterministic per seed, and a part's draw does not depend on which others are named
    same = ActionNoise({"right_arm": 0.05}).offsets(7, 200)["action.right_arm"]
    assert np.array_equal(same, offs[7]["action.right_arm"])


def test_action_noise_disturbs_the_asked_fraction_of_attempts_and_refuses_bad_settings():
    from gala_exp.synth.sim_demos import ActionNoise

    noise = ActionNoise({"left_arm": 0.1}, fraction=0.3)
    n = 2000
    hit = sum(noise.offsets(s, 32) is not None for s in range(n))
    assert abs(hit - 0.3 * n) < 5 * np.sqrt(n * 0.3 * 0.7), hit  # binomial, 5 sigma
    assert ActionNoise({"left_arm": 0.1}, fraction=0.0).offsets(3, 32) is None
    for bad, match in (({"std": {"tail": 0.1}}, "unknown parts"), ({"std": {"waist": -1.0}}, "finite and >= 0"),
                       ({"std": {"waist": float("nan")}}, "finite and >= 0"),
                       ({"std": {}, "knot_steps": 0}, "knot_steps"), ({"std": {}, "fraction": 1.5}, "fraction")):
        with pytest.raises(ValueError, match=match):
            ActionNoise(**bad)


def test_a_disturbed_rollout_executes_label_plus_offset_and_records_the_experts_label():
    """On the fake env (joints move halfway to their targets), the recorded states follow the *executed* targets,
    the recorded actions are the expert's commands, and executed - recorded is exactly the drawn offset."""
    from gala_exp.synth.sim_demos import ActionNoise

    noise = ActionNoise({"right_arm": 0.05, "waist": 0.03})
    env, expert = FakeSimEnv(render=False, max_steps=64), FakeExpert()
    seed = episode_seed(0, "demos/suite/TaskA", 0)
    r = rollout(env, expert, task="suite/TaskA", attempt=0, seed=seed, max_steps=64, noise=noise)
    assert r.success and r.disturbed and r.executed.shape == r.actions.shape
    offs = noise.offsets(seed, 64)
    want = np.zeros_like(r.actions)
    for key, v in offs.items():
        a, b = MODALITY_GROUPS[key.split(".", 1)[1]]
        want[:, a:b] = v[: r.steps]
    assert np.allclose(r.executed - r.actions, want, atol=1e-6)  # float32 chunks: exact up to their rounding
    assert np.abs(want).max() > 0.01  # it was disturbed
    clean = rollout(FakeSimEnv(render=False, max_steps=64), FakeExpert(), task="suite/TaskA", attempt=0, seed=seed,
                    max_steps=64)
    assert np.array_equal(r.actions, clean.actions[: r.steps])  # the labels are the expert's, not the disturbance
    # the states obey the env's own dynamics under the executed targets (q <- q + (target - q) / 2)
    q = r.states[0]
    for t in range(r.steps - 1):
        q = q + 0.5 * (r.executed[t] - q)
        assert np.allclose(q, r.states[t + 1], atol=1e-5), t
    assert not np.allclose(r.states, clean.states[: r.steps])


def test_disturbed_demos_write_the_labels_and_are_keyed_by_the_noise(tmp_path):
    noise = {"std": {"right_arm": 0.05}, "knot_steps": 8, "fraction": 1.0}
    out = run(tmp_path / "d", noise=noise)
    assert out["tasks"]["suite/TaskA"]["with_regrasp"] == 0  # the fake expert never re-grasps
    att = Rollout.load(sorted((tmp_path / "d" / ".progress" / "TaskA").glob("*.npz"))[0])
    table = pq.read_table(sorted((tmp_path / "d" / "TaskA" / "data").glob("*/*.parquet"))[0]).to_pydict()
    assert np.array_equal(np.asarray(table["action"]), att.actions)  # the labels, not what was executed
    assert not np.allclose(att.executed, att.actions)
    assert json.loads((tmp_path / "d" / "TaskA" / "meta" / "sim_demos.json").read_text())["noise"]["knot_steps"] == 8
    run(tmp_path / "c")
    with pytest.raises(ValueError, match="other settings"):  # a clean root is not continued with noise
        run(tmp_path / "c", noise=noise)
    assert digest(tmp_path / "c") != digest(tmp_path / "d")


def test_knocked_demos_are_keyed_by_the_knock(tmp_path):
    """The knock is part of the settings an attempt depends on: a root made without it is not continued with it,
    and its settings are in each dataset's marker. (The fake env has no object to knock: the window lies after
    its 64-step episodes, so no knock is recorded — knocked_at stays None.)"""
    knock = {"fraction": 1.0, "steps": [500, 600], "spin": 14.0}
    out = run(tmp_path / "k", knock=knock)
    assert out["tasks"]["suite/TaskA"]["knocked"] == 0
    att = Rollout.load(sorted((tmp_path / "k" / ".progress" / "TaskA").glob("*.npz"))[0], arrays=False)
    assert att.success and att.knocked_at is None
    assert json.loads((tmp_path / "k" / "TaskA" / "meta" / "sim_demos.json").read_text())["knock"] == knock
    run(tmp_path / "c")
    with pytest.raises(ValueError, match="other settings"):
        run(tmp_path / "c", knock=knock)


@pytest.mark.slow
@pytest.mark.parametrize("task", ["gala_sim/PnPCanToDrawerClose", "gala_sim/PnPNovelBottleFromPlateToBin"])
def test_the_real_suites_newer_tasks_make_demonstrations(task, tmp_path):
    """make_sim_demos covers the drawer and the novel-object tasks in the real simulator: one kept demonstration
    each, the task's own instruction, and the last recorded state re-simulated gives a success by the env's check."""
    pytest.importorskip("robosuite")
    from gala_exp.envs.experts import ScriptedExpert
    from gala_exp.envs.gr1_tabletop import SimEnvFactory
    from gala_exp.envs.tasks import get_task

    out = make_demos([task], tmp_path, env_factory=SimEnvFactory(render=False),
                     render_factory=SimEnvFactory(image_size=64), expert=ScriptedExpert(), episodes_per_task=1,
                     seed=0, workers=0, image_size=64, progress=False)
    root = tmp_path / get_task(task).short
    assert out["tasks"][task]["episodes"] == 1
    tasks = [json.loads(line)["task"] for line in (root / "meta/tasks.jsonl").read_text().splitlines()]
    assert get_task(task).instruction in tasks
    attempt = sorted((tmp_path / ".progress" / get_task(task).short).glob("attempt_*.npz"))[0]
    rec = Rollout.load(attempt)
    assert rec.success and rec.steps < 720
    env = SimEnvFactory(render=False)(task)
    try:
        env.reset(seed=rec.seed)
        env.set_sim_state(rec.sim_states[-1])  # the last step's start, then its recorded targets
        env.step(from_44(rec.executed[-1] if rec.executed is not None else rec.actions[-1]))
        assert all(env.success_terms().values()), env.success_terms()
    finally:
        env.close()
