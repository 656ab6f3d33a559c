"""A demonstration's own actions, replayed through the stage-2 policy path, reproduce its success.

One real scripted demonstration of the embedded suite is written by ``make_demos`` (conftest's ``plate_demos``);
the stage-2 datamodule reads it (the same path training takes: sample -> collate -> Stage2Batcher: encoded state,
normalised chunk); a stand-in module answers each query with the datamodule's normalised chunk for the frame the
env is at, and checks on the way that the state it was handed is the state training saw at that frame and that
the frame it sees is the frame training decodes there; :class:`VLAPolicy` de-normalises with the datamodule's
statistics and the protocol executes 16 actions per query on the demonstration's own layout. Any off-by-one in the chunk timing, any key-order or
normalisation mismatch, or a frame from another step shows up as a failed episode or a failed check."""

from __future__ import annotations

import pytest

pytest.importorskip("robosuite")
pytest.importorskip("transformers", reason="the VLA policy path needs transformers")

from gala_exp.data.collate import collate  # noqa: E402
from gala_exp.data.datamodule import GalaDataModule  # noqa: E402
from gala_exp.contracts.rollout import ACTION_STEPS, episode_seed, run_episode  # noqa: E402
from gala_exp.envs.gr1_tabletop import SimEnvFactory  # noqa: E402
from gala_exp.policies.vla import VLAPolicy  # noqa: E402
from gala_exp.synth.sim_demos import Rollout  # noqa: E402
from gala_testing import StandInHead  # noqa: E402

TASK = "gala_sim/PnPCanFromPlateToBin"
ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]


class TeacherModule:
    """Answers query q with the datamodule's normalised chunk of frame 16 q (checking the inputs it was handed)."""

    def __init__(self, dm: GalaDataModule, episode: int) -> None:
        self.dm, self.episode, self.queries = dm, episode, 0
        src = dm.sources[0]
        self.length = src.reader.episode(episode).length
        self.model = type("M", (), {"metadata": dm.stage2_metadata(), "action_head": StandInHead()})()
        self.state_errors, self.image_errors = [], []

    def eval(self):
        return self

    def predict_action(self, batch, **kw):
        t = min(self.queries * ACTION_STEPS, self.length - 1)
        self.queries += 1
        src, layout = self.dm.sources[0], self.dm.layout
        g = min(t + round(self.dm.goal_offset_s * src.reader.fps), self.length - 1)
        b = self.dm.make_geometry(collate([src.sample(self.episode, t, g, layout)]), train=False)
        self.state_errors.append(float((batch["state"] - b["state"]).abs().max()))
        self.image_errors.append(float((batch["image"].float() - b["image"].float()).abs().mean()))
        return b["action"]


@pytest.mark.parametrize("relative", [False, True], ids=["absolute", "relative"])
def test_a_demonstration_replayed_through_the_policy_path_succeeds(plate_demos, relative):
    demo = plate_demos
    src = {"demo": {"embodiment": "gr1_fourier", "root": str(demo / TASK.split("/")[-1]),
                    "cameras": {"observation.images.ego_view": 0}, "state_groups": ORDER, "action_groups": ORDER}}
    dm = GalaDataModule(src, stage="stage2", image_size=(128, 128), num_views=1, num_points=256, batch_size=1,
                        num_workers=0, state_dim=29, action_dim=29, val_fraction=0.5, min_val_episodes=1,
                        augment=None, seed=0, stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2},
                                                      "relative_actions": relative})
    dm.setup()
    episode = 0
    attempt = sorted((demo / ".progress" / TASK.split("/")[-1]).glob("attempt_*.npz"))[0]
    rec = Rollout.load(attempt, arrays=False)
    assert rec.success and rec.seed == episode_seed(0, "demos/" + TASK, rec.attempt)
    teacher = TeacherModule(dm, episode)
    policy = VLAPolicy(teacher)
    env = SimEnvFactory()(TASK)
    try:
        result, _ = run_episode(env, policy, task="demos/" + TASK, episode=rec.attempt, seed=0)
    finally:
        env.close()
    assert result.seed == rec.seed
    assert result.success, f"replayed demonstration failed after {result.steps} steps (it succeeded in {rec.steps})"
    assert abs(result.success_step - rec.steps) <= 2
    # the policy was handed, at every query, the state training encodes at that frame: to float32 rounding until the
    # hand reaches the can (the first 6 queries: pregrasp and approach), then within the drift that float32 joints
    # and chunks (the demonstration ran on float64) leave in contact-rich physics (measured: up to 0.02 rad, a
    # finger, with relative chunks)
    errors = teacher.state_errors
    assert max(errors[:6]) < 1e-5 and max(errors) < 5e-2, errors
    # ... and the frame training decodes there (the live render vs the mp4's frame: codec error only)
    assert max(teacher.image_errors) < 6.0, teacher.image_errors
