"""The procedural hand against independent references: MuJoCo's kinematics and geoms, closed-form geometry
(point-to-segment distances, ray casting, mirror maps) and eq. 16 computed here from scratch."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from gala_exp.embodiments.procedural_hand import (
    JOINT_NAMES,
    KEYPOINT_NAMES,
    OPENPOSE_BONES,
    POSE_NAMES,
    ProceduralHand,
)

M = np.diag([-1.0, 1.0, 1.0])
WRIST, THUMB_CMC, INDEX_MCP, MIDDLE_MCP, PINKY_MCP = 0, 1, 5, 9, 17
MCPS = [5, 9, 13, 17]
TIPS = [4, 8, 12, 16, 20]
CASES = [("right", 1.0), ("left", 1.0), ("right", 0.85)]


def random_poses(hand, n, seed):
    """n random poses within the limits, with random wrist positions and unit quaternions (w x y z)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(hand.joint_limits[:, 0], hand.joint_limits[:, 1], size=(n, hand.num_joints))
    pos = rng.uniform(-0.5, 0.5, size=(n, 3))
    quat = rng.normal(size=(n, 4))
    return q, pos, quat / np.linalg.norm(quat, axis=1, keepdims=True)


def quat_to_mat(quat):
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, quat)
    return out.reshape(3, 3)


def compiled(hand, **kw):
    model = mujoco.MjModel.from_xml_string(hand.mjcf(**kw))
    return model, mujoco.MjData(model)


def mujoco_pose(hand, model, data, q, pos, quat, prefix=None):
    """MuJoCo's own kinematics: keypoint sites (21, 3) and capsule geoms (centre, axis, half length, radius)."""
    hand.set_qpos(model, data, q, pos, quat, name_prefix=prefix)
    mujoco.mj_kinematics(model, data)
    pre = hand.default_prefix() if prefix is None else prefix
    sites = np.array([data.site(pre + n).xpos for n in KEYPOINT_NAMES])
    geoms = [(data.geom(pre + c).xpos.copy(), data.geom(pre + c).xmat.reshape(3, 3)[:, 2].copy(),
              model.geom(pre + c).size[1], model.geom(pre + c).size[0]) for c in hand.capsule_names]
    return sites, geoms


def segment_distance(points, a, b):
    d = b - a
    t = np.clip((points - a) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def rays_hit(origins, dirs, triangles):
    """(R,) bool: does the ray origin + t dir, t > 0, cross any triangle (Moller-Trumbore, two-sided)?"""
    v0, e1, e2 = triangles[:, 0], triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]
    p = np.cross(dirs[:, None], e2[None])  # (R, F, 3)
    det = np.einsum("rfk,fk->rf", p, e1)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origins[:, None] - v0[None]
    u = np.einsum("rfk,rfk->rf", s, p) * inv
    qv = np.cross(s, e1[None])
    v = np.einsum("rk,rfk->rf", dirs, qv) * inv
    t = np.einsum("fk,rfk->rf", e2, qv) * inv
    return (ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)).any(axis=1)


def eq16(kp):
    """App. A-a eq. 15-16 on OpenPose keypoints -> columns x, y, z."""
    n = lambda v: v / np.linalg.norm(v)  # noqa: E731
    y_t = n(kp[MCPS].mean(0) - kp[WRIST])
    x_t = n(kp[INDEX_MCP] - kp[PINKY_MCP])
    z = n(np.cross(x_t, y_t))
    x = n(np.cross(y_t, z))
    return np.stack([x, n(np.cross(z, x)), z], axis=1)


@pytest.mark.parametrize("side,scale", CASES)
def test_keypoints_equal_mujoco_sites(side, scale):
    hand = ProceduralHand(side, scale=scale)
    model, data = compiled(hand)
    assert model.nq == 7 + len(JOINT_NAMES) and model.nsite == 21
    np.testing.assert_allclose(model.jnt_range[1:], hand.joint_limits)  # the free joint has none
    q, pos, quat = random_poses(hand, 50, seed=1)
    ref = np.stack([mujoco_pose(hand, model, data, *x)[0] for x in zip(q, pos, quat)])
    rot = np.stack([quat_to_mat(x) for x in quat])
    tf = np.tile(np.eye(4), (50, 1, 1))
    tf[:, :3, :3], tf[:, :3, 3] = rot, pos
    # one batched call per wrist-pose form; numpy and torch float64 inputs
    for wrist in [(pos, quat), (pos, rot), tf]:
        np.testing.assert_allclose(hand.keypoints(q, wrist), ref, atol=1e-6, rtol=0)
    kt = hand.keypoints(torch.from_numpy(q), (torch.from_numpy(pos), torch.from_numpy(quat)))
    assert kt.dtype == torch.float64
    np.testing.assert_allclose(kt.numpy(), ref, atol=1e-6, rtol=0)
    # the standalone model's qpos layout
    data.qpos[:] = hand.qpos(q[0], pos[0], quat[0])
    mujoco.mj_kinematics(model, data)
    np.testing.assert_allclose(data.site_xpos, ref[0], atol=1e-6, rtol=0)


def test_keypoints_broadcast_torch_float32():
    hand = ProceduralHand("right")
    model, data = compiled(hand)
    q, pos, quat = random_poses(hand, 6, seed=2)
    out = hand.keypoints(torch.tensor(q, dtype=torch.float32).reshape(2, 3, -1),
                         (torch.tensor(pos[0], dtype=torch.float32), torch.tensor(quat[0], dtype=torch.float32)))
    assert out.shape == (2, 3, 21, 3) and out.dtype == torch.float32
    ref = np.stack([mujoco_pose(hand, model, data, qi, pos[0], quat[0])[0] for qi in q]).reshape(2, 3, 21, 3)
    np.testing.assert_allclose(out.numpy(), ref, atol=1e-5, rtol=0)


@pytest.mark.parametrize("side,scale", CASES)
def test_mesh_vertices_lie_on_mujoco_capsules(side, scale):
    hand = ProceduralHand(side, scale=scale)
    model, data = compiled(hand)
    q, pos, quat = random_poses(hand, 8, seed=3)
    verts, faces = hand.mesh(q, (pos, quat))
    assert verts.dtype == np.float32 and faces.dtype == np.int64
    assert verts.shape == (8, hand.num_vertices, 3) and 600 <= hand.num_vertices <= 1200
    assert faces.min() == 0 and faces.max() == hand.num_vertices - 1
    assert np.array_equal(np.unique(faces), np.arange(hand.num_vertices))  # no stray vertices
    for i in range(8):
        _, geoms = mujoco_pose(hand, model, data, q[i], pos[i], quat[i])
        for c, (centre, axis, half, radius) in enumerate(geoms):
            v = verts[i][hand.vertex_capsule == c].astype(np.float64)
            if len(v):
                d = segment_distance(v, centre - half * axis, centre + half * axis)
                np.testing.assert_allclose(d, radius, atol=2e-6, err_msg=hand.capsule_names[c])


def test_mesh_topology_is_fixed():
    faces = [ProceduralHand(s, scale=k).mesh(np.zeros(20))[1] for s, k in [("right", 1.0), ("right", 0.85)]]
    hand = ProceduralHand("right")
    q, pos, quat = random_poses(hand, 3, seed=4)
    for qi, p, r in zip(q, pos, quat):
        v, f = hand.mesh(qi, (p, r))
        assert v.shape == (hand.num_vertices, 3)
        faces.append(f)
    assert all(np.array_equal(f, faces[0]) for f in faces)
    # the left mesh corresponds vertex for vertex, with the winding reversed (normals stay outward)
    assert np.array_equal(ProceduralHand("left").faces, faces[0][:, ::-1])


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("pose", ["open", "fist", "pinch", "random"])
def test_mesh_encloses_the_bones(side, pose):
    hand = ProceduralHand(side)
    q = random_poses(hand, 1, seed=5)[0][0] if pose == "random" else hand.pose(pose)
    kp = hand.keypoints(q)
    verts, faces = hand.mesh(q)
    tri = verts.astype(np.float64)[faces]
    # points along every OpenPose bone: from inside a closed surface every ray leaves through it
    t = np.linspace(0.05, 0.95, 5)[:, None]
    points = np.concatenate([kp[a] + t * (kp[b] - kp[a]) for a, b in OPENPOSE_BONES])
    dirs = np.concatenate([np.eye(3), -np.eye(3), [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]])
    dirs = dirs @ np.linalg.qr(np.random.default_rng(6).normal(size=(3, 3)))[0]  # off the mesh's symmetry planes
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    hit = rays_hit(np.repeat(points, len(dirs), 0), np.tile(dirs, (len(points), 1)), tri)
    assert hit.all(), f"{(~hit).sum()} of {hit.size} rays escape"
    # a point outside the hand is not enclosed: the check can fail
    outside = kp[MIDDLE_MCP] + np.array([0.0, 0.0, 0.05])
    assert not rays_hit(np.repeat(outside[None], len(dirs), 0), dirs, tri).all()
    # fingertips are surface points: the distal capsule's pole vertex
    d = np.linalg.norm(verts[None].astype(np.float64) - kp[TIPS][:, None], axis=-1).min(axis=1)
    assert d.max() < 1e-6


def test_left_is_the_mirror_of_the_right():
    right, left = ProceduralHand("right"), ProceduralHand("left")
    q, pos, quat = random_poses(right, 30, seed=7)
    rot = np.stack([quat_to_mat(x) for x in quat])
    np.testing.assert_allclose(left.keypoints(q), right.keypoints(q) @ M, atol=1e-9, rtol=0)
    # with a wrist pose: mirroring the world maps (p, R) to (M p, M R M), still a rotation
    np.testing.assert_allclose(left.keypoints(q, (pos, rot)), right.keypoints(q, (pos @ M, M @ rot @ M)) @ M,
                               atol=1e-9, rtol=0)
    np.testing.assert_allclose(left.mesh(q[:3])[0], right.mesh(q[:3])[0] @ M, atol=1e-6, rtol=0)
    # palm down, fingers +y: the right thumb points to world -x, the left thumb to +x
    for hand, sign in [(right, -1.0), (left, 1.0)]:
        kp = hand.keypoints(hand.rest_pose())
        assert np.sign(kp[4, 0] - kp[0, 0]) == sign and np.sign(kp[1, 0]) == sign


@pytest.mark.parametrize("side", ["right", "left"])
def test_anatomy_at_rest(side):
    hand = ProceduralHand(side)
    kp = hand.keypoints(hand.rest_pose())
    assert 0.08 <= np.linalg.norm(kp[MIDDLE_MCP] - kp[WRIST]) <= 0.10
    assert 0.17 <= np.linalg.norm(kp[12] - kp[WRIST]) <= 0.20  # hand length, wrist to middle fingertip
    assert np.all(kp[TIPS[1:], 1] > kp[MCPS, 1] + 0.05)  # fingers extended along +y
    # MCPs ordered across the palm index..pinky, away from the thumb side
    thumb_side = np.sign(kp[THUMB_CMC, 0])
    across = -thumb_side * kp[MCPS, 0]
    assert np.all(np.diff(across) > 0.01)
    # the thumb's CMC is on the radial side: beyond the index MCP's side of the palm's midline
    radial = kp[INDEX_MCP] - kp[PINKY_MCP]
    assert (kp[THUMB_CMC] - kp[MCPS].mean(0)) @ radial > 0
    # the palm's width and the phalanx lengths decrease distally in every finger
    for d in range(1, 5):
        lengths = np.linalg.norm(np.diff(kp[1 + 4 * d:5 + 4 * d], axis=0), axis=1)
        assert 0.015 < lengths.min() and lengths[0] > lengths[1] and lengths.max() < 0.05


@pytest.mark.parametrize("side", ["right", "left"])
def test_flexion_moves_fingertips_to_the_palm_side(side):
    hand = ProceduralHand(side)
    rest = hand.keypoints(hand.rest_pose())
    palm_normal = np.array([0.0, 0.0, -1.0])  # palm down at rest, both sides
    for d, digit in enumerate(["thumb", "index", "middle", "ring", "pinky"]):
        for joint in ([f"{digit}_mcp_flex", f"{digit}_pip", f"{digit}_dip"] if digit != "thumb"
                      else ["thumb_cmc_abd", "thumb_mcp", "thumb_ip"]):
            q = hand.rest_pose()
            q[hand.joint_names.index(joint)] = 0.6
            tip = hand.keypoints(q)[TIPS[d]]
            assert (tip - rest[TIPS[d]]) @ palm_normal > 0.005, joint
    # spreading moves index and pinky apart, thumb cmc flexion swings the thumb tip towards the little finger
    q = hand.rest_pose()
    for f in ["index", "ring", "pinky"]:
        q[hand.joint_names.index(f"{f}_mcp_abd")] = 0.3
    spread = hand.keypoints(q)
    assert np.linalg.norm(spread[8] - spread[20]) > np.linalg.norm(rest[8] - rest[20]) + 0.02
    q = hand.rest_pose()
    q[hand.joint_names.index("thumb_cmc_flex")] = 0.6
    ulnar = rest[PINKY_MCP] - rest[INDEX_MCP]
    assert (hand.keypoints(q)[4] - rest[4]) @ ulnar > 0


@pytest.mark.parametrize("side,expected_z", [("right", -1.0), ("left", 1.0)])
def test_palm_frame_orientation(side, expected_z):
    """Eq. 16 at rest, palm down, fingers +y: z out of the palm (world -z) for the right hand, out of the back
    (world +z) for the left; fingers along +y and the thumb on +x in the frame for both."""
    hand = ProceduralHand(side)
    kp = hand.keypoints(hand.rest_pose())
    r = eq16(kp)
    assert r[:, 2] @ np.array([0.0, 0.0, expected_z]) > 0.99
    assert r[:, 1] @ np.array([0.0, 1.0, 0.0]) > 0.99
    local = (kp - kp[WRIST]) @ r
    assert local[THUMB_CMC, 0] > 0.01 and local[4, 0] > 0.03 and local[12, 1] > 0.15
    # the frame is the same anatomical frame for any wrist pose
    rot = quat_to_mat(np.array([0.3, -0.5, 0.7, 0.2]) / np.linalg.norm([0.3, -0.5, 0.7, 0.2]))
    np.testing.assert_allclose(eq16(hand.keypoints(hand.rest_pose(), (np.ones(3), rot))), rot @ r, atol=1e-9)


def test_named_poses():
    hand = ProceduralHand("right")
    for name in POSE_NAMES:
        q = hand.pose(name)
        assert q.shape == (20,) and np.all(q >= hand.joint_limits[:, 0]) and np.all(q <= hand.joint_limits[:, 1])
    assert np.array_equal(hand.pose("release"), hand.pose("open")) and not hand.pose("open").any()
    with pytest.raises(KeyError, match="unknown hand pose 'jazz'"):
        hand.pose("jazz")
    rest = hand.keypoints(hand.rest_pose())
    dist = lambda kp, a, b: np.linalg.norm(kp[a] - kp[b], axis=-1)  # noqa: E731
    pinch = hand.keypoints(hand.pose("pinch"))
    assert dist(pinch, 4, 8) < 0.02 < dist(rest, 4, 8)
    fist = hand.keypoints(hand.pose("fist"))
    palm = fist[MCPS].mean(0)
    assert np.all(np.linalg.norm(fist[TIPS[1:]] - palm, axis=1) < 0.05)
    point = hand.keypoints(hand.pose("point"))
    assert dist(point, 8, 0) > 0.15 and np.all(dist(point, TIPS[2:], 0) < 0.10)
    wave = hand.keypoints(hand.pose("wave"))
    assert np.all(dist(wave, TIPS[1:-1], TIPS[2:]) > dist(rest, TIPS[1:-1], TIPS[2:]))


def test_two_hands_compose_into_one_scene():
    """mjcf_body pieces of both hands in a scene of our own, in degrees, with named poses set by prefix."""
    right, left = ProceduralHand("right"), ProceduralHand("left")
    pr, pl = right.mjcf_body("R/", pos=(0.2, 0, 0), angle="degree"), left.mjcf_body("L/", angle="degree")
    xml = f"""<mujoco><compiler angle="degree"/><default>{pr.default}{pl.default}</default>
      <asset>{pr.asset}{pl.asset}</asset>
      <worldbody><light pos="0 0 1"/><geom type="plane" size="1 1 0.1"/>{pr.body}{pl.body}</worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    assert model.nq == 2 * 27
    np.testing.assert_allclose(model.joint("L/index_pip").range, left.joint_limits[left.joint_names.index("index_pip")])
    for hand, pre, pose, pos in [(right, "R/", "fist", (0.1, 0.2, 0.3)), (left, "L/", "pinch", (-0.1, 0.0, 0.2))]:
        hand.set_qpos(model, data, hand.pose(pose), pos, (0.9, 0.1, 0.3, 0.2), name_prefix=pre)
    mujoco.mj_kinematics(model, data)
    for hand, pre, pose, pos in [(right, "R/", "fist", (0.1, 0.2, 0.3)), (left, "L/", "pinch", (-0.1, 0.0, 0.2))]:
        sites = np.array([data.site(pre + n).xpos for n in KEYPOINT_NAMES])
        np.testing.assert_allclose(sites, hand.keypoints(hand.pose(pose), (pos, (0.9, 0.1, 0.3, 0.2))), atol=1e-6)
    with pytest.raises(KeyError, match='prefix "X/"'):
        right.set_qpos(model, data, right.rest_pose(), name_prefix="X/")


@pytest.mark.parametrize("side", ["right", "left"])
def test_offscreen_render_shows_the_hand(side):
    hand = ProceduralHand(side)
    model, data = compiled(hand)
    empty = mujoco.MjModel.from_xml_string(hand.mjcf().replace(hand.mjcf_body().body, ""))
    images = {}
    for key, m in [("hand", model), ("empty", empty)]:
        d = mujoco.MjData(m)
        if key == "hand":
            hand.set_qpos(m, d, hand.pose("wave"))
        mujoco.mj_forward(m, d)
        renderer = mujoco.Renderer(m, 96, 96)
        try:
            renderer.update_scene(d, camera=f"{side}_overhead")
            images[key] = renderer.render().copy()
        finally:
            renderer.close()
    background = images["empty"]
    assert np.ptp(background) == 0  # a uniform background without the hand
    foreground = np.abs(images["hand"].astype(int) - background.astype(int)).sum(-1) > 30
    assert 0.05 < foreground.mean() < 0.8
    # skin-coloured: red above blue where the hand is
    px = images["hand"][foreground].astype(int)
    assert np.median(px[:, 0] - px[:, 2]) > 10


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="side"):
        ProceduralHand("middle")
    with pytest.raises(ValueError, match="scale"):
        ProceduralHand("right", scale=0.0)
    hand = ProceduralHand("right")
    with pytest.raises(ValueError, match=r"\(\.\.\., 20\)"):
        hand.keypoints(np.zeros(19))
    with pytest.raises(ValueError, match="non-finite"):
        hand.mesh(np.full(20, np.nan))
    with pytest.raises(ValueError, match="wrist rotation"):
        hand.keypoints(np.zeros(20), (np.zeros(3), np.eye(2)))
    with pytest.raises(ValueError, match="wrist_pose"):
        hand.keypoints(np.zeros(20), np.zeros(7))
    with pytest.raises(ValueError, match="zero norm"):
        hand.keypoints(np.zeros(20), (np.zeros(3), np.zeros(4)))
    with pytest.raises(ValueError, match="broadcast"):
        hand.keypoints(np.zeros((4, 20)), (np.zeros((3, 3)), np.eye(3)))
    with pytest.raises(ValueError, match="angle"):
        hand.mjcf_body(angle="gradian")
