"""Multi-embodiment co-training through the bridge alone (experiment=stage2_multi): a source with `actions: false`
reads no actions, so stage 2's normaliser is the one fitted without it (exactly), its samples reach the VLA with no
action and no state (``has_action`` false: the action loss sees none of them), and each embodiment's frames go
through its own transform (a full-frame camera is not cropped to RoboCasa's letterbox)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

pytest.importorskip("transformers", reason="stage 2 needs transformers (docs/design.md §10)")

from gala_exp.data.datamodule import GalaDataModule  # noqa: E402
from gala_exp.data.sources import SourceConfig  # noqa: E402
from gala_exp.processors.stage2 import (ActionNormalizer, GR1VideoTransform, Stage2Batcher,  # noqa: E402
                                        embodiment_slots)
from gala_exp.synth.sample_datasets import make_droid_v30, make_gr1_v20, make_human_v30  # noqa: E402

ORDER = ["right_arm", "right_hand", "left_arm", "left_hand", "waist"]
FULL_FRAME = {"content_top": 0.0, "content_height": 1.0}


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    base = tmp_path_factory.mktemp("action_free")
    return {"gr1": make_gr1_v20(base / "gr1", episodes=4, length=40, image_hw=(64, 64)).root,
            "droid": make_droid_v30(base / "droid", episodes=3, length=30, image_hw=(64, 64)).root,
            "human": make_human_v30(base / "human", episodes=2, length=30, image_hw=(64, 64)).root}


def sources(roots, *, others=True, **human):
    out = {"gr1": {"embodiment": "gr1_fourier", "root": str(roots["gr1"]), "cameras": {"ego_view": 0},
                   "state_groups": ORDER, "action_groups": ORDER}}
    if others:
        out["droid"] = {"embodiment": "robotiq_2f85", "root": str(roots["droid"]),
                        "cameras": {"observation.images.exterior_1_left": 0}, "actions": False}
        out["human"] = {"embodiment": "human_hand", "root": str(roots["human"]),
                        "cameras": {"observation.images.ego": 0}, "actions": False, **human}
    return out


def make_dm(srcs, **stage2):
    return GalaDataModule(srcs, stage="stage2", image_size=(64, 64), num_views=1, num_points=256, batch_size=12,
                          num_workers=0, state_dim=29, action_dim=29, goal_offset_s=0.4, val_fraction=0.34,
                          min_val_episodes=1, augment=None, seed=0, weighting="uniform",
                          stage2={"stage1_input": {"image_size": [96, 96], "num_views": 2}, "relative_actions": True,
                                  **stage2})


def test_action_free_sources_leave_the_normaliser_and_take_no_action_or_state(roots):
    dm = make_dm(sources(roots), video_by_embodiment={"robotiq_2f85": FULL_FRAME, "human_hand": FULL_FRAME})
    dm.setup()
    alone = make_dm(sources(roots, others=False))
    alone.setup()
    # the GR-1 episodes split alike (a per-source split), so the fit sees exactly the same actions
    assert np.array_equal(dm.splits["gr1"]["train"], alone.splits["gr1"]["train"])
    assert dm.stage2_metadata() == alone.stage2_metadata()  # one embodiment with actions, the same statistics
    assert [s.action_key is None for s in dm.sources] == [False, True, True]
    gr1 = dm.embodiment_names.index("gr1_fourier")
    seen = set()
    for raw in [next(iter(dm.train_dataloader())), next(iter(dm.val_dataloader()))]:
        b = dm.make_geometry(raw, train=False)
        is_gr1 = raw["embodiment"].long() == gr1
        seen |= set(raw["embodiment"].tolist())
        assert torch.equal(b["has_action"], is_gr1)
        assert not b["action_mask"][~is_gr1].any() and not b["state_mask"][~is_gr1].any()
        assert (b["action"][~is_gr1] == 0).all() and (b["state"][~is_gr1] == 0).all()
        assert b["action_mask"][is_gr1][:, 0, :29].all()  # every GR-1 chunk (steps past an episode's end masked)
        assert b["state_mask"][is_gr1][:, :58].all()  # 29 joints, sin and cos each
    assert len(seen) == 3  # the uniform draw reaches every source


def test_a_source_without_actions_must_say_so_in_stage_2(roots):
    srcs = sources(roots)
    del srcs["human"]["actions"]
    dm = make_dm(srcs)
    with pytest.raises(KeyError, match=r"human.*actions=false to train the bridge alone"):
        dm.setup()
    with pytest.raises(ValueError, match="actions must be true or false"):
        SourceConfig.from_config({"embodiment": "human_hand", "root": "/x", "actions": "no"}, name="h")
    with pytest.raises(ValueError, match="does not read"):
        SourceConfig.from_config({"embodiment": "gr1_fourier", "root": "/x", "actions": False,
                                  "action_groups": ORDER}, name="g")
    assert SourceConfig.from_config({"embodiment": "gr1_fourier", "root": "/x"}, name="g").actions is True


@pytest.mark.parametrize("name, match", [("robotiq_3f", "unknown embodiment"),
                                         ("gr1_fourier", "the embodiment with actions")])
def test_video_by_embodiment_names_other_embodiments(roots, name, match):
    dm = make_dm(sources(roots), video_by_embodiment={name: FULL_FRAME})
    dm.setup()
    with pytest.raises(ValueError, match=match):
        dm.stage2_metadata()


def test_each_embodiment_frames_go_through_its_own_transform():
    """Per-sample frames equal the sample's embodiment's transform applied alone (evaluation: deterministic); a
    batch of one embodiment draws exactly what the base transform alone draws, training included."""
    keys = [(k, 2) for k in ("a", "b")]
    norm = ActionNormalizer(keys, {k: np.zeros(2) for k, _ in keys}, {k: np.ones(2) for k, _ in keys})
    vocab = ["gr1_fourier", "robotiq_2f85", "human_hand"]
    base = GR1VideoTransform(size=32)
    full = GR1VideoTransform(size=32, **FULL_FRAME)
    batcher = Stage2Batcher(keys, norm, embodiment_slots(vocab), video=base, videos={1: full, 2: full})
    plain = Stage2Batcher(keys, norm, embodiment_slots(vocab), video=base)
    g = torch.Generator().manual_seed(0)
    images = torch.randint(0, 256, (6, 3, 64, 48), dtype=torch.uint8, generator=g)
    ids = torch.tensor([0, 1, 2, 0, 1, 0])
    out = batcher.frames(images, ids, train=False)
    other = ids != 0
    torch.testing.assert_close(out[~other], base(images[~other], train=False), rtol=0, atol=0)
    torch.testing.assert_close(out[other], full(images[other], train=False), rtol=0, atol=0)
    assert not torch.allclose(out[other], base(images[other], train=False))  # the crops differ
    zeros = torch.zeros(6, dtype=torch.long)
    a = batcher.frames(images, zeros, train=True, generator=torch.Generator().manual_seed(3))
    b = plain.frames(images, zeros, train=True, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    with pytest.raises(ValueError, match="one image size per batch"):
        Stage2Batcher(keys, norm, embodiment_slots(vocab), video=base, videos={1: GR1VideoTransform(size=64)})
    with pytest.raises(ValueError, match="outside the vocabulary"):
        Stage2Batcher(keys, norm, embodiment_slots(vocab), video=base, videos={7: full})
