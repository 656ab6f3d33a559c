"""What each embodiment declares for the rest of the house: native units (checked against the models), keypoint
slots, wrist poses and the id vocabulary; and that a new embodiment registered here, without editing `data/`, is
picked up by the keypoints, the motion target, the clouds and the config vocabulary."""

from __future__ import annotations

import pytest
import torch

from gala_exp import embodiments
from gala_exp.embodiments import registry
from gala_exp.embodiments.keypoints import KEYPOINT_SLOTS, NUM_KEYPOINT_SLOTS, gripper_slots
from gala_exp.embodiments.registry import JOINT_KIND_UNITS, NATIVE_UNITS, Embodiment
from gala_exp.geometry.end_effector import EndEffector
from gala_exp.geometry.rotations import matrix_to_rot6d, rotvec_to_matrix

ROBOTS = ("robotiq_2f85", "panda_gripper", "gr1_fourier", "inspire")
#: The shipped vocabulary, in id order: model parameters keyed on an id (and every zoo checkpoint) rely on it.
SHIPPED_VOCABULARY = ("human_hand", "robotiq_2f85", "gr1_fourier", "inspire", "panda_gripper", "xhand")


def _state(emb: Embodiment) -> torch.Tensor:
    """A mid-range state of the widest layout: 0.3 everywhere (inside every joint range the shipped models have)."""
    return torch.full((1, max(emb.state_dims)), 0.3, dtype=torch.float64)


def _native_to_joints(emb: Embodiment, side: str) -> dict[int, list[tuple[int, float]]]:
    """native dim -> [(joint, dq / dnative)] found by moving each state entry alone."""
    base = _state(emb)
    nat0, q0 = emb.native(base)[side], emb.state_to_joints(base)[side]
    links: dict[int, list[tuple[int, float]]] = {}
    for s in range(base.shape[1]):
        moved = base.clone()
        moved[0, s] += 0.01
        dn = emb.native(moved)[side][0] - nat0[0]
        dq = emb.state_to_joints(moved)[side][0] - q0[0]
        for k in torch.nonzero(dn.abs() > 0).flatten().tolist():
            links.setdefault(k, [])
            links[k] += [(j, float(dq[j] / dn[k])) for j in torch.nonzero(dq.abs() > 0).flatten().tolist()]
    return links


# ----------------------------------------------------------------------------------------------------------------
# native units


@pytest.mark.parametrize("name", ROBOTS)
def test_native_units_follow_the_model_joints(name):
    """A native dim copied onto model joints has their unit (MuJoCo hinge -> rad, slide -> m); one that is rescaled
    before it reaches a joint is not a joint coordinate, and only Robotiq's normalised command is that."""
    emb = embodiments.get(name)
    assert len(emb.native_units) == emb.native_dim and set(emb.native_units) <= set(NATIVE_UNITS)
    for side in emb.sides:
        kinds = emb.end_effector(side).joint_kinds
        links = _native_to_joints(emb, side)
        assert sorted(links) == list(range(emb.native_dim)), f"{name}: every native dim drives some joint"
        for k, driven in links.items():
            assert driven, f"{name} native dim {k} drives no joint"
            if all(abs(gain - 1.0) < 1e-9 for _, gain in driven):  # copied: the joints' own unit
                assert {JOINT_KIND_UNITS[kinds[j]] for j, _ in driven} == {emb.native_units[k]}, (name, k)
            else:
                assert emb.native_units[k] == "opening", (name, k, driven)


def test_robotiq_native_is_the_opening_command_not_an_angle():
    """0 and 1 of the recorded position land on the driver joint's limits (robosuite's rescaling): a command in
    [0, 1], not radians."""
    from gala_exp.embodiments import robotiq

    emb = embodiments.get("robotiq_2f85")
    assert emb.native_units == ("opening",)
    ee = emb.end_effector("right")
    assert ee.joint_kinds[0] == "revolute"
    for g, limit in ((0.0, 0), (1.0, 1)):
        state = torch.zeros(1, 8, dtype=torch.float64)
        state[0, 7] = g
        assert float(emb.native(state)["right"][0, 0]) == g
        assert float(emb.state_to_joints(state)["right"][0, 0]) == pytest.approx(float(ee.joint_limits[0, limit]))
    assert robotiq.CLOSED_ANGLE != 1.0  # so the native value and the joint angle really differ in scale


def test_xhand_units_are_its_revolute_joints(tmp_path, restore_xhand_entry):
    from test_registry import xhand_standin_urdf

    from gala_exp.embodiments import xhand

    f = tmp_path / "xhand_right.urdf"
    f.write_text(xhand_standin_urdf())
    emb = xhand.register_xhand(f)
    assert emb.native_units == ("rad",) * 12
    assert {JOINT_KIND_UNITS[k] for k in emb.end_effector("right").joint_kinds} == {"rad"}
    spec = emb.keypoint_spec("right")
    assert spec[0] == ("root",) and spec[1] == ("origin", "right_hand_thumb_link1")
    assert spec[6] == ("tip", "right_hand_thumb_link3") and spec[8] == ("tip", "right_hand_mid_link2")


def test_units_are_required_and_checked():
    with pytest.raises(ValueError, match="native_units"):
        Embodiment(name="u", kind="gripper", sides=("right",), state_dims=(1,), native_dim=1, state_layout="1-d")
    with pytest.raises(ValueError, match="native_units"):
        Embodiment(name="u", kind="gripper", sides=("right",), state_dims=(1,), native_dim=1, state_layout="1-d",
                   native_units=("deg",))


@pytest.fixture
def restore_xhand_entry():
    before = registry._REGISTRY.get("xhand")
    yield
    registry._REGISTRY["xhand"] = before


# ----------------------------------------------------------------------------------------------------------------
# keypoints and wrist poses


@pytest.mark.parametrize("name", ROBOTS)
def test_keypoint_specs_name_links_of_the_models(name):
    emb = embodiments.get(name)
    for side in emb.sides:
        spec = emb.keypoint_spec(side)  # checked against the model's links
        assert len(spec) == NUM_KEYPOINT_SLOTS and spec[0] == ("root",)
        present = [KEYPOINT_SLOTS[i] for i, s in enumerate(spec) if s is not None]
        if emb.kind == "gripper":
            assert present == ["wrist", "thumb_tip", "index_tip"]
        else:
            assert present == list(KEYPOINT_SLOTS)


def test_keypoint_spec_errors_name_the_embodiment():
    with pytest.raises(KeyError, match="human_hand"):
        embodiments.get("human_hand").keypoint_spec("right")
    with pytest.raises(KeyError, match=r"panda_gripper \(right\).*finger_joint1_tip"):
        embodiments.get("panda_gripper").keypoint_spec("right", ["right_gripper", "rightfinger"])


def test_wrist_poses_only_where_the_layout_records_them():
    widths = {name: tuple(d for d in embodiments.get(name).state_dims if embodiments.get(name).has_wrist_pose(d))
              for name in embodiments.names()}
    assert widths == {"human_hand": (), "robotiq_2f85": (), "panda_gripper": (), "gr1_fourier": (),
                      "inspire": (21, 42), "xhand": (21,)}
    with pytest.raises(ValueError, match="records no wrist pose"):
        embodiments.get("xhand").wrist_pose(torch.zeros(1, 18))
    R = rotvec_to_matrix(torch.tensor([[0.3, -0.2, 0.1]], dtype=torch.float64))
    state = torch.cat([torch.tensor([[1.0, 2.0, 3.0]], dtype=torch.float64), matrix_to_rot6d(R),
                       torch.zeros(1, 12, dtype=torch.float64)], dim=1)
    for name in ("inspire", "xhand"):
        Rx, p = embodiments.get(name).wrist_pose(state)["right"]
        torch.testing.assert_close(Rx, R, rtol=0, atol=1e-12)
        torch.testing.assert_close(p, state[:, :3], rtol=0, atol=0)


# ----------------------------------------------------------------------------------------------------------------
# the vocabulary


def test_vocabulary_is_the_registration_order_and_the_configs_read_it(tmp_path):
    from omegaconf import OmegaConf

    from gala_exp.data.datamodule import DEFAULT_EMBODIMENTS
    from gala_testing import compose_config

    assert embodiments.vocabulary() == SHIPPED_VOCABULARY == DEFAULT_EMBODIMENTS
    for data in ("mini", "gala_mixture", "robocasa_gr1", "v2r_probe"):
        cfg = compose_config([f"data={data}"], tmp_path=tmp_path)
        assert OmegaConf.to_container(cfg.data, resolve=True)["embodiments"] == list(SHIPPED_VOCABULARY), data
        assert cfg.data.num_embodiments == len(SHIPPED_VOCABULARY), data


# ----------------------------------------------------------------------------------------------------------------
# a new embodiment, registered here only

TOY = "toy_slider"
#: A one-jaw gripper: a palm box and a jaw on a prismatic joint along root x; its jaw tip points along root +z.
TOY_URDF = """<robot name="toy_slider">
  <link name="palm"><collision><origin xyz="0 0 0.02"/><geometry><box size="0.06 0.02 0.04"/></geometry>
    </collision></link>
  <link name="jaw"><collision><origin xyz="0 0 0.03"/><geometry><box size="0.01 0.02 0.06"/></geometry>
    </collision></link>
  <link name="post"><collision><origin xyz="0 0 0.03"/><geometry><box size="0.01 0.02 0.06"/></geometry>
    </collision></link>
  <joint name="jaw_slide" type="prismatic"><parent link="palm"/><child link="jaw"/><origin xyz="0.02 0 0.04"/>
    <axis xyz="1 0 0"/><limit lower="0" upper="0.03" effort="1" velocity="1"/></joint>
  <joint name="post_fixed" type="fixed"><parent link="palm"/><child link="post"/><origin xyz="-0.02 0 0.04"/></joint>
</robot>"""
#: [0:3] wrist position (m) | [3:9] 6-d wrist rotation | [9] jaw position (m).
TOY_STATE_DIM = 10


@pytest.fixture
def toy(tmp_path):
    urdf = tmp_path / "toy_slider.urdf"
    urdf.write_text(TOY_URDF)

    def end_effector(side: str) -> EndEffector:
        return EndEffector.from_urdf(urdf, n_points=64, bank_size=256)

    def wrist_pose(state):
        from gala_exp.geometry.rotations import rot6d_to_matrix

        return {"right": (rot6d_to_matrix(state[:, 3:9]), state[:, 0:3])}

    emb = embodiments.register(Embodiment(
        name=TOY, kind="gripper", sides=("right",), state_dims=(TOY_STATE_DIM,), native_dim=1,
        state_layout="10-d: wrist position 3 | 6-d rotation | jaw position (m)", models={"right": str(urdf)},
        joints_fn=lambda s: {"right": s[:, 9:10]}, native_fn=lambda s: {"right": s[:, 9:10]},
        end_effector_fn=end_effector, rotation_fn=lambda side, ee: torch.eye(3),
        native_units=("m",), keypoints_fn=lambda side, links: gripper_slots("jaw", "post"),
        wrist_pose_fn=wrist_pose, wrist_pose_dims=(TOY_STATE_DIM,)))
    yield emb
    embodiments.unregister(TOY)
    assert TOY not in embodiments.names() and embodiments.vocabulary() == SHIPPED_VOCABULARY


def _toy_states() -> torch.Tensor:
    """(2, 10): start and goal; the goal moved 5 cm along the start's x, turned 0.2 rad about z, jaw +1 cm."""
    R_g = rotvec_to_matrix(torch.tensor([0.0, 0.0, 0.2], dtype=torch.float64))
    start = torch.cat([torch.zeros(3, dtype=torch.float64), matrix_to_rot6d(torch.eye(3, dtype=torch.float64)),
                       torch.tensor([0.01], dtype=torch.float64)])
    goal = torch.cat([torch.tensor([0.05, 0.0, 0.0], dtype=torch.float64), matrix_to_rot6d(R_g),
                      torch.tensor([0.02], dtype=torch.float64)])
    return torch.stack([start, goal])


def test_a_new_embodiment_reaches_units_keypoints_motion_clouds_and_the_vocabulary(toy, tmp_path):
    from omegaconf import OmegaConf

    from gala_exp.data.clouds import CONTRACT_KEYS, CloudBuilder
    from gala_exp.data.keypoints import RobotKeypoints
    from gala_exp.data.motion import MOTION_DIM, motion_target
    from gala_testing import compose_config

    # units, against its own model
    ee = toy.end_effector("right")
    assert [JOINT_KIND_UNITS[k] for k in ee.joint_kinds] == list(toy.native_units) == ["m"]

    # the vocabulary: a new id after the shipped ones, in the registry and in every resolved data config
    vocab = embodiments.vocabulary()
    assert vocab == (*SHIPPED_VOCABULARY, TOY)
    cfg = compose_config([], tmp_path=tmp_path)
    data = OmegaConf.to_container(cfg.data, resolve=True)
    assert data["embodiments"] == list(vocab) and data["num_embodiments"] == len(vocab)
    assert OmegaConf.to_container(cfg.model, resolve=True)["num_embodiments"] == len(vocab)

    # keypoints: data/keypoints evaluates the slots the toy declared
    states = _toy_states()
    q = toy.state_to_joints(states)["right"]
    kp = RobotKeypoints(ee.to(dtype=torch.float64), toy.keypoint_spec("right"))(q)  # (2, 11, 3)
    assert kp.shape == (2, NUM_KEYPOINT_SLOTS, 3)
    torch.testing.assert_close(kp[1, 6] - kp[0, 6], torch.tensor([0.01, 0.0, 0.0], dtype=torch.float64))
    assert float(kp[0, 6, 2]) == pytest.approx(0.10, abs=1e-6) and abs(float(kp[0, 6, 0]) - 0.03) <= 0.005 + 1e-6
    torch.testing.assert_close(kp[1, 7], kp[0, 7])  # the fixed post does not move

    # the motion target, from the toy's wrist pose and native vector
    assert toy.has_wrist_pose(TOY_STATE_DIM)
    nat, pose = toy.native(states), toy.wrist_pose(states)
    y, blocks, dims = motion_target({"right": nat["right"][:1]}, {"right": nat["right"][1:]},
                                    {"right": (pose["right"][0][:1], pose["right"][1][:1])},
                                    {"right": (pose["right"][0][1:], pose["right"][1][1:])})
    assert y.shape == (1, MOTION_DIM) and blocks.tolist() == [[True, True, True]]
    torch.testing.assert_close(y[0, :7], torch.tensor([0.05, 0, 0, 0, 0, 0.2, 0.01]), rtol=0, atol=1e-6)
    assert dims[0].tolist() == [True] * 7 + [False] * 11

    # the clouds: a collated-looking batch with the toy's id goes through CloudBuilder
    e = vocab.index(TOY)
    builder = CloudBuilder([embodiments.get(n) for n in vocab], {}, num_points=32)
    joints = torch.zeros(1, 2, 2, 12)
    joints[0, :, 1, :1] = q.float()
    joints_mask = torch.zeros(1, 2, 2, dtype=torch.bool)
    joints_mask[0, :, 1] = True
    batch = {k: torch.zeros(1) for k in CONTRACT_KEYS}
    batch.update(joints=joints, joints_mask=joints_mask, hand_vertices=torch.zeros(1, 2, 2, 1, 3),
                 hand_keypoints=torch.zeros(1, 2, 2, 21, 3), hand_valid=torch.zeros(1, 2, 2, dtype=torch.bool),
                 wrist_pose=torch.eye(4).expand(1, 2, 2, 4, 4), wrist_pose_mask=torch.zeros(1, 2, 2, dtype=torch.bool),
                 embodiment=torch.tensor([e]), dataset=torch.tensor([0]), episode=torch.tensor([0]),
                 frame=torch.tensor([0]), language=["toy"])
    out = builder(batch, train=False)
    assert out["points"].shape == (1, 2, 2, 32, 3) and out["points_mask"][0].tolist() == [[False, True]] * 2
    assert out["keypoints_slot_mask"][0, 0, 1].tolist() == [s is not None for s in gripper_slots("jaw", "post")]
    assert float(out["points"][0, :, 1].abs().sum()) > 0 and float(out["points"][0, :, 0].abs().sum()) == 0
