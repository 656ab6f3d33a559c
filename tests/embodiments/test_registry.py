"""The embodiment registry: shipped entries, state -> joints maps (against robosuite and the MJCFs), errors."""

from __future__ import annotations

import math
import warnings

import mujoco
import numpy as np
import pytest
import torch

from gala_exp import embodiments
from gala_exp.embodiments import registry
from gala_exp.embodiments.registry import Embodiment, robosuite_gripper_file

SHIPPED = {"human_hand", "robotiq_2f85", "panda_gripper", "gr1_fourier", "inspire", "xhand"}
ROBOTS = ("robotiq_2f85", "panda_gripper", "gr1_fourier", "inspire")
JOINTS_PER_SIDE = {"robotiq_2f85": 6, "panda_gripper": 2, "gr1_fourier": 11, "inspire": 12}


def xhand_standin_urdf(n_joints: int = 12) -> str:
    """A right hand of boxes with XHand's joint count (thumb 3, index 3, middle/ring/pinky 2): palm -z, fingers +y,
    thumb towards -x in the root frame (the procedural human hand's rest layout)."""
    inertial = ('<inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/>'
                '</inertial>')
    links = [f'<link name="right_hand_link">{inertial}<collision><origin xyz="0 0.045 0"/>'
             '<geometry><box size="0.08 0.09 0.02"/></geometry></collision></link>']
    joints = []
    digits = {"thumb": ((-0.04, 0.03, -0.01), 3), "index": ((-0.03, 0.09, 0), 3), "mid": ((-0.01, 0.09, 0), 2),
              "ring": ((0.01, 0.09, 0), 2), "pinky": ((0.03, 0.09, 0), 2)}
    count = 0
    for digit, (base, n) in digits.items():
        parent, origin = "right_hand_link", base
        for k in range(n):
            if count == n_joints:
                break
            name = f"right_hand_{digit}_link{k + 1}"
            links.append(f'<link name="{name}">{inertial}<collision><origin xyz="0 0.015 0"/>'
                         '<geometry><box size="0.016 0.03 0.014"/></geometry></collision></link>')
            axis = "0 0 1" if (k == 0 and digit in ("thumb", "index")) else "-1 0 0"  # abduction, else flexion
            joints.append(f'<joint name="right_hand_{digit}_joint{k + 1}" type="revolute"><parent link="{parent}"/>'
                          f'<child link="{name}"/><origin xyz="{origin[0]} {origin[1]} {origin[2]}"/>'
                          f'<axis xyz="{axis}"/><limit lower="0" upper="1.5" effort="1" velocity="1"/></joint>')
            parent, origin = name, (0, 0.03, 0)
            count += 1
    return ('<robot name="xhand_standin"><mujoco><compiler fusestatic="false"/></mujoco>' + "".join(links)
            + "".join(joints) + "</robot>")


@pytest.fixture
def restore_xhand():
    before = registry._REGISTRY.get("xhand")
    yield
    registry._REGISTRY["xhand"] = before


def random_state(emb: Embodiment, batch: int, seed: int, dim: int | None = None) -> torch.Tensor:
    """A plausible state: joints within their limits where the layout is known, noise elsewhere."""
    g = torch.Generator().manual_seed(seed)
    S = dim or emb.state_dims[0]
    s = torch.randn(batch, S, generator=g, dtype=torch.float64) * 0.1
    u = torch.rand(batch, S, generator=g, dtype=torch.float64)
    if emb.name == "robotiq_2f85":
        s[:, 7] = u[:, 7]
    elif emb.name == "panda_gripper":
        s[:, 7], s[:, 8] = 0.04 * u[:, 7], -0.04 * u[:, 8]
    elif emb.name == "gr1_fourier":
        s[:, 7:13], s[:, 29:35] = 1.2 * u[:, 7:13], 1.2 * u[:, 29:35]
    elif emb.name == "inspire":
        for off in range(0, S, 21):
            s[:, off + 9:off + 21] = 0.6 * u[:, off + 9:off + 21]
    return s


# ----------------------------------------------------------------------------------------------------------------


def test_shipped_names_and_kinds():
    assert SHIPPED <= set(embodiments.names())
    assert embodiments.names() == sorted(embodiments.names())
    kinds = {n: embodiments.get(n).kind for n in SHIPPED}
    assert kinds == {"human_hand": "human", "robotiq_2f85": "gripper", "panda_gripper": "gripper",
                     "gr1_fourier": "dexterous", "inspire": "dexterous", "xhand": "dexterous"}
    assert embodiments.get("robotiq_2f85").sides == ("right",)
    assert embodiments.get("gr1_fourier").sides == ("left", "right")


@pytest.mark.parametrize("name", ROBOTS)
def test_robot_entries_build(name):
    emb = embodiments.get(name)
    ees = emb.end_effectors
    assert set(ees) == set(emb.sides)
    for side, ee in ees.items():
        assert ee.num_joints == JOINTS_PER_SIDE[name]
        R = emb.canonical_rotation[side].double()
        assert R.shape == (3, 3)
        torch.testing.assert_close(R @ R.T, torch.eye(3, dtype=torch.float64), rtol=0, atol=1e-6)
        assert abs(float(torch.linalg.det(R)) - 1.0) < 1e-6


@pytest.mark.parametrize("name", ROBOTS)
def test_state_to_joints_native_and_point_cloud_shapes(name):
    emb = embodiments.get(name)
    for dim in emb.state_dims:
        state = random_state(emb, 3, seed=0, dim=dim)
        joints = emb.state_to_joints(state)
        expect_sides = {"right"} if (name == "inspire" and dim == 21) else set(emb.sides)
        assert set(joints) == expect_sides
        for side, q in joints.items():
            assert q.shape == (3, emb.end_effector(side).num_joints)
        native = emb.native(state)
        assert {k: v.shape for k, v in native.items()} == {s: (3, emb.native_dim) for s in expect_sides}
        clouds = emb.point_cloud(state.float())
        assert set(clouds) == expect_sides
        for c in clouds.values():
            assert c.shape == (3, 1024, 3) and c.dtype == torch.float32 and bool(torch.isfinite(c).all())
            # a hand/gripper is decimetres across: metres, root-centred
            assert 0.03 < float(c.abs().max()) < 0.4


def test_point_cloud_is_the_rotated_root_frame_cloud():
    """The documented contract c = C R p_root, with the axis convention C applied last."""
    emb = embodiments.get("gr1_fourier")
    state = random_state(emb, 2, seed=1).float()
    # the same generator seed for all three: each draws the same per-frame subsets of the banks, side by side
    clouds = emb.point_cloud(state, torch.Generator().manual_seed(0))
    C = torch.tensor([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    turned = emb.point_cloud(state, torch.Generator().manual_seed(0), convention=C)
    gen = torch.Generator().manual_seed(0)
    for side, q in emb.state_to_joints(state).items():
        root = emb.end_effector(side).point_cloud(q, gen)
        torch.testing.assert_close(clouds[side], root @ emb.canonical_rotation[side].T, rtol=0, atol=1e-6)
        torch.testing.assert_close(turned[side], clouds[side] @ C.T, rtol=0, atol=1e-6)


def test_unknown_name_suggests_close_matches():
    with pytest.raises(KeyError, match="gr1_fourier"):
        embodiments.get("gr1_fourrier")
    with pytest.raises(KeyError, match="Registered"):
        embodiments.get("definitely_not_a_robot")


@pytest.mark.parametrize("name", ROBOTS)
def test_wrong_state_shapes_are_clear(name):
    emb = embodiments.get(name)
    bad = max(emb.state_dims) + 1
    with pytest.raises(ValueError, match=rf"{name}.*S in"):
        emb.state_to_joints(torch.zeros(2, bad))
    with pytest.raises(ValueError, match="shape"):
        emb.point_cloud(torch.zeros(emb.state_dims[0]))
    with pytest.raises(ValueError, match="floating"):
        emb.state_to_joints(torch.zeros(2, emb.state_dims[0], dtype=torch.long))


def test_register_warns_on_duplicates():
    def make():
        return Embodiment(name="_test_dummy", kind="gripper", sides=("right",), state_dims=(1,), native_dim=1,
                          state_layout="1-d", joints_fn=lambda s: {"right": s}, native_units=("rad",))

    try:
        embodiments.register(make)
        with pytest.warns(UserWarning, match="_test_dummy"):
            embodiments.register(make)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            embodiments.register(make, overwrite=True)
        assert "_test_dummy" in embodiments.names()
    finally:
        registry._REGISTRY.pop("_test_dummy", None)
    with pytest.raises(ValueError, match="kind"):
        Embodiment(name="x", kind="robot", sides=("right",), state_dims=(1,), native_dim=0, state_layout="")


# ----------------------------------------------------------------------------------------------------------------
# the embodiment-specific maps, against robosuite and the MJCF files


@pytest.mark.parametrize("side", ["left", "right"])
def test_gr1_mapping_follows_robosuite_format_action(side):
    from robosuite.models.grippers import FourierLeftHand, FourierRightHand

    from gala_exp.embodiments import fourier

    emb = embodiments.get("gr1_fourier")
    hand_cls = {"left": FourierLeftHand, "right": FourierRightHand}[side]
    per_actuator = hand_cls().format_action(np.arange(6))  # which actuated value each actuator receives
    model = mujoco.MjModel.from_xml_path(str(robosuite_gripper_file(fourier.MODEL_FILES[side])))
    assert model.nu == len(per_actuator) == 11
    value_of_joint = {model.joint(int(model.actuator_trnid[a, 0])).name: int(per_actuator[a]) for a in range(model.nu)}
    ee = emb.end_effector(side)
    assert ee.joint_names == [model.joint(j).name for j in range(model.njnt)]
    expected = [value_of_joint[n] for n in ee.joint_names]

    state = torch.zeros(2, 44, dtype=torch.float64)
    values = torch.tensor([0.11, 0.22, 0.33, 0.44, 0.55, 0.66], dtype=torch.float64)
    state[:, fourier.HAND_SLICES[side]] = values
    other = "right" if side == "left" else "left"
    state[:, fourier.HAND_SLICES[other]] = -1.0  # the other hand's values must not leak in
    q = emb.state_to_joints(state)[side]
    torch.testing.assert_close(q, values[expected].expand(2, -1), rtol=0, atol=0)
    torch.testing.assert_close(emb.native(state)[side], values.expand(2, -1), rtol=0, atol=0)

    # the copies land on one digit each: pinky, ring, middle, index, thumb bend (pitch + distal), thumb rotation
    digits = ["pinky", "ring", "middle", "index", "thumb", "thumb"]
    for name, v in value_of_joint.items():
        assert digits[v] in name, (name, v)
    assert "yaw" in ee.joint_names[expected.index(5)]
    # the GR00T slices are modality.json's (left_hand 7:13, right_hand 29:35)
    assert (fourier.HAND_SLICES["left"], fourier.HAND_SLICES["right"]) == (slice(7, 13), slice(29, 35))


def _modality_slices():
    import json

    from gala_testing import REFERENCE

    f = REFERENCE / "gr1_tabletop_v2.0_meta" / "modality.json"
    state = json.loads(f.read_text())["state"]
    return {s: slice(state[f"{s}_hand"]["start"], state[f"{s}_hand"]["end"]) for s in ("left", "right")}


def test_gr1_slices_match_the_reference_modality_json():
    from gala_exp.embodiments import fourier

    assert _modality_slices() == fourier.HAND_SLICES


def _robotiq_model():
    """robosuite's Robotiq 85 MJCF compiled as robosuite's world compiles it (angles in radians), with the repeated
    mesh declaration removed by plain text surgery (independent of the package's repair)."""
    path = robosuite_gripper_file("robotiq_gripper_85.xml")
    text = path.read_text()
    dup = '<mesh name="robotiq_arg2f_base_link" file="meshes/robotiq_85_gripper/robotiq_arg2f_base_link_vis.stl" />'
    assert dup in text and "<compiler" not in text
    text = text.replace(dup, "").replace('file="meshes/', f'file="{path.parent}/meshes/')
    text = text.replace('<mujoco model="robotiq_gripper_85_model">',
                        '<mujoco model="robotiq_gripper_85_model"><compiler angle="radian"/>')
    return mujoco.MjModel.from_xml_string(text)


def test_robotiq_open_and_closed_are_the_model_limits():
    emb = embodiments.get("robotiq_2f85")
    model = _robotiq_model()
    ee = emb.end_effector("right")
    assert ee.joint_names == [model.joint(j).name for j in range(model.njnt)]
    rng = {n: model.jnt_range[model.joint(n).id] for n in ee.joint_names}
    state = torch.zeros(2, 8, dtype=torch.float64)
    state[0, 7], state[1, 7] = 0.0, 1.0
    q = emb.state_to_joints(state)["right"].numpy()
    # the actuated outer knuckles sit at the ends of their ranges (= the actuators' ctrlrange): open 0, closed 0.8
    for driver in ("finger_joint", "right_outer_knuckle_joint"):
        k = ee.joint_names.index(driver)
        assert q[0, k] == pytest.approx(rng[driver][0]) and q[1, k] == pytest.approx(rng[driver][1])
        act = [a for a in range(model.nu) if model.joint(int(model.actuator_trnid[a, 0])).name == driver][0]
        np.testing.assert_allclose(model.actuator_ctrlrange[act], rng[driver])
    np.testing.assert_allclose(q[0], 0.0)
    # every joint stays inside its MJCF range across the stroke
    for g in np.linspace(0, 1, 11):
        qq = emb.state_to_joints(torch.tensor([[0.0] * 7 + [g]], dtype=torch.float64))["right"].numpy()[0]
        for k, n in enumerate(ee.joint_names):
            assert rng[n][0] - 1e-9 <= qq[k] <= rng[n][1] + 1e-9, (n, g, qq[k])
    assert emb.native(state)["right"].squeeze(1).tolist() == [0.0, 1.0]


def _knuckle_finger_gap(model, q) -> float:
    """Closest approach (m) of the inner knuckle's and the inner finger's mesh vertices at joint positions q."""
    from scipy.spatial import cKDTree

    data = mujoco.MjData(model)
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)

    def verts(name):
        g = model.geom(name).id
        mid = model.geom_dataid[g]
        v = model.mesh_vert[model.mesh_vertadr[mid]:model.mesh_vertadr[mid] + model.mesh_vertnum[mid]]
        return data.geom_xpos[g] + v @ data.geom_xmat[g].reshape(3, 3).T

    return float(cKDTree(verts("left_inner_finger_collision")).query(verts("left_inner_knuckle_collision"))[0].min())


def test_robotiq_linkage_stays_closed():
    """Under the four-bar map the inner knuckle stays attached to the inner finger over the whole stroke (its
    closest approach to the finger does not change); leaving the inner finger uncoupled opens the loop."""
    emb = embodiments.get("robotiq_2f85")
    model = _robotiq_model()
    gs = np.linspace(0, 1, 6)
    gaps = []
    for g in gs:
        q = emb.state_to_joints(torch.tensor([[0.0] * 7 + [g]], dtype=torch.float64))["right"].numpy()[0]
        gaps.append(_knuckle_finger_gap(model, q))
    assert max(gaps) - min(gaps) < 5e-4, gaps
    uncoupled = []
    for g in gs:
        t = 0.8 * g
        uncoupled.append(_knuckle_finger_gap(model, np.array([t, 0.0, t, t, 0.0, t])))
    assert max(uncoupled) - min(uncoupled) > 2e-3, uncoupled


def test_panda_state_is_the_finger_joints():
    emb = embodiments.get("panda_gripper")
    state = random_state(emb, 4, seed=2)
    torch.testing.assert_close(emb.state_to_joints(state)["right"], state[:, 7:9], rtol=0, atol=0)
    model = mujoco.MjModel.from_xml_path(str(robosuite_gripper_file("panda_gripper.xml")))
    assert emb.end_effector("right").joint_names == ["finger_joint1", "finger_joint2"]
    np.testing.assert_allclose(model.jnt_range, [[0.0, 0.04], [-0.04, 0.0]])


def test_inspire_layouts_and_wrist_pose():
    from scipy.spatial.transform import Rotation

    from gala_exp.embodiments import inspire

    emb = embodiments.get("inspire")
    assert emb.end_effector("right").num_joints == 12
    R = Rotation.random(2, random_state=0).as_matrix()
    state = torch.zeros(2, 42, dtype=torch.float64)
    for h, off in (("left", 0), ("right", 21)):
        state[:, off:off + 3] = torch.tensor([[0.1, 0.2, 0.3], [-0.1, 0.0, 0.5]]) + off
        state[:, off + 3:off + 6] = torch.from_numpy(R[:, :, 0])
        state[:, off + 6:off + 9] = torch.from_numpy(R[:, :, 1])
        state[:, off + 9:off + 21] = torch.arange(12, dtype=torch.float64) / 10 + off
    joints = emb.state_to_joints(state)
    torch.testing.assert_close(joints["left"], state[:, 9:21], rtol=0, atol=0)
    torch.testing.assert_close(joints["right"], state[:, 30:42], rtol=0, atol=0)
    torch.testing.assert_close(emb.state_to_joints(state[:, 21:])["right"], state[:, 30:42], rtol=0, atol=0)
    poses = inspire.wrist_pose(state)
    for h, off in (("left", 0), ("right", 21)):
        torch.testing.assert_close(poses[h][0], torch.from_numpy(R), rtol=0, atol=1e-12)
        torch.testing.assert_close(poses[h][1], state[:, off:off + 3], rtol=0, atol=0)


# ----------------------------------------------------------------------------------------------------------------
# xhand


def test_xhand_without_urdf_says_where_to_put_it(monkeypatch, restore_xhand):
    from gala_exp.embodiments import xhand

    monkeypatch.delenv(xhand.ENV_VAR, raising=False)
    registry._REGISTRY["xhand"] = xhand.make()
    emb = embodiments.get("xhand")
    assert emb.state_to_joints(torch.zeros(2, 21))["right"].shape == (2, 12)  # no model needed for the map
    with pytest.raises(FileNotFoundError, match=r"GALA_XHAND_URDF.*register_xhand"):
        emb.end_effector("right")
    with pytest.raises(FileNotFoundError, match="GALA_XHAND_URDF"):
        emb.point_cloud(torch.zeros(1, 12))
    monkeypatch.setenv(xhand.ENV_VAR, "/nonexistent/xhand_right.urdf")
    with pytest.raises(FileNotFoundError, match="/nonexistent/xhand_right.urdf"):
        xhand.make().end_effector("right")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        xhand.register_xhand("/nonexistent/xhand_right.urdf")


def test_xhand_with_a_standin_urdf(tmp_path, monkeypatch, restore_xhand):
    from gala_exp.embodiments import xhand

    f = tmp_path / "xhand_right.urdf"
    f.write_text(xhand_standin_urdf())
    emb = xhand.register_xhand(f)
    assert embodiments.get("xhand") is emb
    ee = emb.end_effector("right")
    assert ee.num_joints == 12 and ee.root_link == "right_hand_link"
    model = mujoco.MjModel.from_xml_path(str(f))
    assert ee.joint_names == [model.joint(j).name for j in range(model.njnt)]
    for S in (12, 18, 21):
        state = torch.rand(3, S, generator=torch.Generator().manual_seed(S))
        q = emb.state_to_joints(state)["right"]
        torch.testing.assert_close(q, state[:, -12:], rtol=0, atol=0)
        c = emb.point_cloud(state)["right"]
        assert c.shape == (3, 1024, 3) and bool(torch.isfinite(c).all())
    # the stand-in lies palm -z, fingers +y, thumb -x in its root frame: eq. 16 gives x = -x_root, y = +y_root and
    # z = -z_root (the palm side of a right hand)
    expect = torch.tensor([[-1.0, 0, 0], [0, 1, 0], [0, 0, -1]])
    torch.testing.assert_close(emb.canonical_rotation["right"], expect, rtol=0, atol=1e-6)
    assert xhand.find_mcp_links(ee.link_names) == tuple(
        f"right_hand_{d}_link1" for d in ("index", "mid", "ring", "pinky"))
    # the env var route builds the same model
    monkeypatch.setenv(xhand.ENV_VAR, str(f))
    assert xhand.make().end_effector("right") is ee  # cached build of the same file

    bad = tmp_path / "eleven.urdf"
    bad.write_text(xhand_standin_urdf(n_joints=11))
    with pytest.raises(ValueError, match="expected 12"):
        xhand.make(bad).end_effector("right")


# ----------------------------------------------------------------------------------------------------------------
# human_hand


def test_human_hand_cloud_from_mesh():
    from gala_exp.embodiments.procedural_hand import ProceduralHand
    from gala_exp.geometry.hand import canonicalize
    from gala_exp.geometry.mesh_sampling import sample_surface
    from scipy.spatial.transform import Rotation

    emb = embodiments.get("human_hand")
    assert emb.kind == "human" and emb.end_effectors == {} and emb.canonical_rotation == {}
    with pytest.raises(ValueError, match="point_cloud_from_mesh"):
        emb.state_to_joints(torch.zeros(1, 3))

    hand = ProceduralHand("right")
    R = torch.from_numpy(Rotation.random(3, random_state=1).as_matrix())
    p = torch.tensor([[0.1, 0.2, 0.3], [0.0, -0.4, 0.6], [0.3, 0.0, 0.0]], dtype=torch.float64)
    q = torch.from_numpy(np.stack([hand.pose("open"), hand.pose("grasp"), hand.pose("fist")]))
    verts, faces = hand.mesh(q, (p, R))
    kp = hand.keypoints(q, (p, R)).float()
    cloud, valid = emb.point_cloud_from_mesh(verts, faces, kp, n=512, generator=torch.Generator().manual_seed(0))
    assert cloud.shape == (3, 512, 3) and valid.all()
    # area-weighted sampling commutes with the rigid canonicalisation: sample in the world with the same draws,
    # then canonicalise
    world = sample_surface(verts, faces, 512, torch.Generator().manual_seed(0))
    torch.testing.assert_close(cloud, canonicalize(world, kp), rtol=0, atol=1e-5)
    # wrist-centred whatever the world placement: a hand is within ~20 cm of its wrist
    assert float(cloud.norm(dim=-1).max()) < 0.25

    kp_bad = kp.clone()
    kp_bad[1] = 0.0  # a degenerate hand (all keypoints at one point)
    kp_bad[2, 5] = float("nan")
    cloud, valid = emb.point_cloud_from_mesh(verts, faces, kp_bad, n=64)
    assert valid.tolist() == [True, False, False]
    assert cloud[1:].abs().max() == 0 and bool(torch.isfinite(cloud).all())
    with pytest.raises(ValueError, match="keypoints"):
        emb.point_cloud_from_mesh(verts, faces, kp[:, :20])


def test_rotation_helpers_match_eq16():
    from gala_exp.geometry.hand import palm_frame

    g = torch.Generator().manual_seed(3)
    kp = torch.randn(21, 3, generator=g, dtype=torch.float64)
    kp[0] = 0
    R_cols, _, ok = palm_frame(kp)
    mcp_mean = kp[[5, 9, 13, 17]].mean(0)
    R = registry.rotation_from_axes(mcp_mean, kp[5] - kp[17])
    assert ok
    torch.testing.assert_close(R, R_cols.T, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="parallel"):
        registry.rotation_from_axes(torch.tensor([0.0, 1, 0]), torch.tensor([0.0, 2, 0]))
    assert not math.isnan(float(R.sum()))
