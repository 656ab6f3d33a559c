"""The state-MLP control (gala_exp.policies.state_mlp): its training pairs are the demonstrations' own actions, a
fitted control drives the demonstration's layout to success in closed loop, and it refuses what it cannot read.

The independent references: the expert's recorded actions (the ``.progress`` attempts, written before any dataset
is), the simulator's own success check."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from gala_exp.contracts.gr00t import PRIVILEGED_KEY, ObservationError  # noqa: E402
from gala_exp.contracts.rollout import episode_seed, run_episode  # noqa: E402
from gala_exp.envs.gr1_tabletop import GR1TabletopEnv  # noqa: E402
from gala_exp.policies.state_mlp import PARTS, StateMLPPolicy, load_demo_chunks, train_state_mlp  # noqa: E402
from gala_exp.synth.sim_demos import Rollout, from_44  # noqa: E402

TASK = "gala_sim/PnPCanFromPlateToBin"
NAME = TASK.split("/")[-1]
STEPS = 1500  # 384k samples over the two demonstrations' ~490 frames (600 was too few: a failed episode)


def _attempts(root):
    return [Rollout.load(p) for p in sorted((root / ".progress" / NAME).glob("attempt_*.npz"))
            if Rollout.load(p, arrays=False).success]


def test_the_training_pairs_are_the_demonstrations_own_actions(plate_demos):
    data = load_demo_chunks([plate_demos / NAME], horizon=16, relative=True, privileged=True)
    attempts = _attempts(plate_demos)
    assert len(attempts) == 2 and len(data["x"]) == sum(r.steps for r in attempts)
    dims = data["dims"]
    d = sum(dims.values())
    assert d == 29 and data["x"].shape[1] == d + 1 + 6 and data["y"].shape[1] == 16 * d
    start = 0
    for r in attempts:  # datasets are written in attempt order
        n = r.steps
        parts = from_44(r.actions)
        acts = np.concatenate([parts[f"action.{p}"] for p in PARTS], 1)  # (n, d): the parts in PARTS order
        state = data["x"][start:start + n, :d]
        chunks = data["y"][start:start + n].reshape(n, 16, d) + state[:, None]
        for t in (0, 1, n // 2, n - 16, n - 1):
            want = acts[np.minimum(np.arange(t, t + 16), n - 1)]  # past the end: the last action repeats
            np.testing.assert_allclose(chunks[t], want, atol=1e-5)
        assert np.all(data["episode"][start:start + n] == data["episode"][start])
        start += n


def _fitted(plate_demos, seed):
    data = load_demo_chunks([plate_demos / NAME])
    model, curve = train_state_mlp(data, steps=STEPS, batch_size=256, seed=seed, progress=False, log_every=200)
    assert curve[-1][1] < 0.2 * curve[0][1], curve  # it fits: the standardised error falls well below its start
    return model


def test_a_fitted_control_answers_the_expert_at_its_demonstration_states(plate_demos, tmp_path):
    """Teacher-forced through the env: at the saved simulator state of every chunk boundary of a demonstration, the
    env's own observation (joints read from MuJoCo, ``state.environment``, the instruction) goes through the policy,
    whose absolute chunk must be the expert's recorded one — far closer than holding the joints still. Any key-order,
    offset, instruction or privileged-state mismatch between training and acting shows up here."""
    path = tmp_path / "state_mlp.pt"
    _fitted(plate_demos, 0).save(path)
    policy = StateMLPPolicy(path)
    r = _attempts(plate_demos)[0]
    parts = from_44(r.actions)
    acts = {p: parts[f"action.{p}"] for p in PARTS}
    env = GR1TabletopEnv(TASK, render=False, privileged=True, max_steps=720)
    err, hold = [], []
    try:
        env.reset(seed=r.seed)
        for t in range(0, r.steps, 16):
            env.set_sim_state(r.sim_states[t])
            obs = env.observation()
            chunk = policy.get_action(obs)
            idx = np.minimum(np.arange(t, t + 16), r.steps - 1)
            for p in PARTS:
                err.append(np.abs(chunk[f"action.{p}"] - acts[p][idx]).max())
                hold.append(np.abs(obs[f"state.{p}"][None] - acts[p][idx]).max())
    finally:
        env.close()
    assert max(err) < 0.25 and np.mean(err) < 0.25 * np.mean(hold), (max(err), np.mean(err), np.mean(hold))


@pytest.mark.slow
def test_fitted_controls_drive_their_demonstration_layout_to_success(plate_demos, tmp_path):
    """Closed loop on the demonstration's own layout, five training seeds: measured 4 of 5 at 1,500 steps (seed 3
    failed), so at least 3 must succeed."""
    r = _attempts(plate_demos)[0]
    assert r.seed == episode_seed(0, "demos/" + TASK, r.attempt)
    wins = []
    for seed in range(5):
        path = tmp_path / f"state_mlp_{seed}.pt"
        _fitted(plate_demos, seed).save(path)
        env = GR1TabletopEnv(TASK, render=False, privileged=True, max_steps=720)
        try:
            result, _ = run_episode(env, StateMLPPolicy(path), task="demos/" + TASK, episode=r.attempt, seed=0)
        finally:
            env.close()
        assert result.seed == r.seed
        wins.append(bool(result.success and abs(result.success_step - r.steps) <= 48))
    assert sum(wins) >= 3, wins


def test_the_control_refuses_what_it_cannot_read(plate_demos, tmp_path):
    path = tmp_path / "state_mlp.pt"
    data = load_demo_chunks([plate_demos / NAME])
    train_state_mlp(data, steps=2, progress=False, log_every=1)[0].save(path)
    policy = StateMLPPolicy(path)
    assert "video" not in str(policy.get_modality_config()["video"]["modality_keys"])
    obs = {f"state.{p}": np.zeros(d) for p, d in data["dims"].items()}
    obs[PRIVILEGED_KEY] = np.zeros(6)
    obs["annotation.human.coarse_action"] = data["instructions"][0]
    chunk = policy.get_action(obs)
    assert set(chunk) == {f"action.{p}" for p in PARTS} and chunk["action.right_arm"].shape == (16, 7)
    with pytest.raises(ObservationError, match="not one the control was trained on"):
        policy.get_action({**obs, "annotation.human.coarse_action": "juggle the can"})
    with pytest.raises(ObservationError, match="environment"):
        policy.get_action({k: v for k, v in obs.items() if k != PRIVILEGED_KEY})
