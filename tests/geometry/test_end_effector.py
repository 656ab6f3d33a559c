"""EndEffector (App. A-b, eq. 17-19) against MuJoCo's own kinematics, closed-form surfaces and analytic areas."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from gala_exp.geometry.end_effector import BANK_OVERSAMPLE, EndEffector, clear_cache

# A root with a free joint (must not matter: transforms are root-relative) and a non-identity world pose; nested
# bodies with non-identity quats; a hinge off the body origin, a joint with ref, a body with two joints, a slide on
# an oblique axis, an intermediate body without geoms; geom offsets/quats; one visual-only geom.
BOXES_MJCF = """
<mujoco model="boxes">
  <worldbody>
    <body name="base" pos="0.3 -0.2 0.5" quat="0.8 0.2 -0.3 0.4">
      <freejoint name="float"/>
      <geom name="palm" type="box" size="0.04 0.03 0.01" pos="0.01 0 0.02" quat="0.9 0 0.3 0.1"/>
      <geom name="palm_vis" type="box" size="0.05 0.05 0.05" pos="0 0 -0.3" contype="0" conaffinity="0" group="1"/>
      <site name="s0" pos="0 0 0"/>
      <body name="finger_a" pos="0.03 0.01 0.04" quat="0.7 0.1 0.7 0.1">
        <joint name="a_hinge" type="hinge" axis="0 1 0.3" pos="0.005 0 -0.01" range="-1 1.2"/>
        <geom name="a_box" type="box" size="0.01 0.008 0.025" pos="0 0 0.025"/>
        <body name="finger_a_tip" pos="0 0 0.05" quat="0.95 0.3 0 0">
          <joint name="a_tip_hinge" type="hinge" axis="1 0 0" pos="0 0.004 0" range="0 1.5" ref="0.3"/>
          <joint name="a_tip_slide" type="slide" axis="0 0.2 1" range="-0.01 0.02"/>
          <geom name="a_tip_box" type="box" size="0.008 0.008 0.015" pos="0 0 0.015" quat="0.9 0.1 0.1 0.1"/>
          <geom name="a_tip_box2" type="box" size="0.004 0.005 0.006" pos="0 0 0.045"/>
        </body>
      </body>
      <body name="spacer" pos="0 0.05 0" quat="0.9 0 0 0.44">
        <site name="s1"/>
        <body name="finger_b" pos="-0.03 0 0.04" quat="0.6 -0.2 0.1 0.77">
          <joint name="b_slide" type="slide" axis="1 1 0" range="-0.02 0.03"/>
          <geom name="b_box" type="box" size="0.012 0.006 0.02" contype="0" conaffinity="1"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

PRIMITIVES_MJCF = """
<mujoco model="primitives">
  <worldbody>
    <body name="root" quat="0.5 0.5 0.5 0.5">
      <geom name="sph" type="sphere" size="0.02" pos="0 0 0.01"/>
      <body name="cap_link" pos="0 0.03 0" quat="0.9 0.3 0.2 0.1">
        <joint name="j1" type="hinge" axis="1 0 0" range="-1 1"/>
        <geom name="cap" type="capsule" size="0.01 0.03" pos="0 0 0.04" quat="0.8 0 0.6 0"/>
        <body name="cyl_link" pos="0 0 0.08">
          <joint name="j2" type="hinge" axis="0 1 0" pos="0 0 -0.01" range="-1 1"/>
          <geom name="cyl" type="cylinder" size="0.012 0.02" pos="0.01 0 0.02"/>
          <geom name="ell" type="ellipsoid" size="0.01 0.015 0.02" pos="-0.02 0 0.03" quat="0.9 0.1 0 0.3"/>
        </body>
      </body>
      <body name="fromto_link" pos="0 -0.03 0">
        <joint name="j3" type="slide" axis="0 0 1" range="0 0.05"/>
        <geom name="cap2" type="capsule" fromto="0 0 0 0.02 0.03 0.04" size="0.008"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""

BOX_HALF = {  # half extents of every box geom in BOXES_MJCF that is a collision geom, per body
    "base": [(0.04, 0.03, 0.01)],
    "finger_a": [(0.01, 0.008, 0.025)],
    "finger_a_tip": [(0.008, 0.008, 0.015), (0.004, 0.005, 0.006)],
    "finger_b": [(0.012, 0.006, 0.02)],
}


def box_area(h) -> float:
    a, b, c = h
    return 8.0 * (a * b + b * c + c * a)


def random_q(ee: EndEffector, n: int, seed: int) -> np.ndarray:
    lo = ee.joint_limits[:, 0].double().numpy()
    hi = ee.joint_limits[:, 1].double().numpy()
    lo = np.where(np.isfinite(lo), lo, -math.pi)
    hi = np.where(np.isfinite(hi), hi, math.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo)))


def mujoco_relative_poses(model, q: np.ndarray, joint_names, root: str, bodies, seed: int = 0):
    """(B, L, 4, 4) body poses relative to ``root`` from mj_kinematics, the root's free joint (if any) randomised."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    out = np.zeros((len(q), len(bodies), 4, 4))
    for b in range(len(q)):
        for j in free:
            a = model.jnt_qposadr[j]
            data.qpos[a:a + 3] = rng.normal(size=3)
            data.qpos[a + 3:a + 7] = Rotation.random(random_state=rng).as_quat()[[3, 0, 1, 2]]
        for k, n in enumerate(joint_names):
            data.qpos[model.jnt_qposadr[model.joint(n).id]] = q[b, k]
        mujoco.mj_kinematics(model, data)
        r0 = data.xmat[model.body(root).id].reshape(3, 3)
        p0 = data.xpos[model.body(root).id]
        for l, name in enumerate(bodies):
            i = model.body(name).id
            out[b, l, :3, :3] = r0.T @ data.xmat[i].reshape(3, 3)
            out[b, l, :3, 3] = r0.T @ (data.xpos[i] - p0)
            out[b, l, 3, 3] = 1.0
    return out


def mujoco_geom_poses(model, q, joint_names, root: str):
    """{geom name: (B, 4, 4)} geom poses relative to ``root``."""
    data = mujoco.MjData(model)
    out = {model.geom(g).name: np.zeros((len(q), 4, 4)) for g in range(model.ngeom)}
    for b in range(len(q)):
        for k, n in enumerate(joint_names):
            data.qpos[model.jnt_qposadr[model.joint(n).id]] = q[b, k]
        mujoco.mj_kinematics(model, data)
        r0 = data.xmat[model.body(root).id].reshape(3, 3)
        p0 = data.xpos[model.body(root).id]
        for g in range(model.ngeom):
            T = out[model.geom(g).name][b]
            T[:3, :3] = r0.T @ data.geom_xmat[g].reshape(3, 3)
            T[:3, 3] = r0.T @ (data.geom_xpos[g] - p0)
            T[3, 3] = 1.0
    return out


def surface_distance(kind: str, size: np.ndarray, p: np.ndarray) -> np.ndarray:
    """|signed distance| of geom-frame points ``p`` (n, 3) to the analytic surface (exact at the surface)."""
    if kind == "box":
        return np.abs((np.abs(p) - size[:3]).max(axis=1))
    if kind == "sphere":
        return np.abs(np.linalg.norm(p, axis=1) - size[0])
    if kind == "capsule":
        z = np.clip(p[:, 2], -size[1], size[1])
        return np.abs(np.linalg.norm(p - np.stack([0 * z, 0 * z, z], 1), axis=1) - size[0])
    if kind == "cylinder":
        return np.abs(np.maximum(np.linalg.norm(p[:, :2], axis=1) - size[0], np.abs(p[:, 2]) - size[1]))
    if kind == "ellipsoid":  # first-order distance from the implicit function
        f = np.linalg.norm(p / size[:3], axis=1)
        return np.abs(f - 1.0) * size[:3].min()
    raise AssertionError(kind)


def assert_on_geoms(model, ee: EndEffector, q: np.ndarray, cloud: np.ndarray, links_of_point: np.ndarray,
                    rel_tol: float = 0.01, box_tol: float = 2e-6):
    """Every point lies on the analytic surface of a collision geom of its own link: within ``box_tol`` (m) of a box,
    within ``rel_tol`` times the radius of a curved primitive (those are tessellated)."""
    poses = mujoco_geom_poses(model, q, ee.joint_names, ee.root_link)
    kinds = {mujoco.mjtGeom.mjGEOM_BOX: "box", mujoco.mjtGeom.mjGEOM_SPHERE: "sphere",
             mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule", mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
             mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid"}
    for b in range(len(q)):
        for l, link in enumerate(ee.link_names):
            sel = links_of_point[b] == l
            pts = cloud[b, sel]
            best = np.full(len(pts), np.inf)
            for g in range(model.ngeom):
                if model.body(int(model.geom_bodyid[g])).name != link:
                    continue
                if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
                    continue  # visual
                T = poses[model.geom(g).name][b]
                local = (pts - T[:3, 3]) @ T[:3, :3]
                kind = kinds[int(model.geom_type[g])]
                radius = model.geom_size[g][:3].min() if kind == "ellipsoid" else model.geom_size[g][0]
                scale = box_tol if kind == "box" else rel_tol * radius
                best = np.minimum(best, surface_distance(kind, model.geom_size[g], local) / scale)
            assert best.max() < 1.0, (link, best.max())


@pytest.fixture(scope="module")
def boxes_model():
    return mujoco.MjModel.from_xml_string(BOXES_MJCF)


@pytest.fixture(scope="module")
def boxes():
    return EndEffector.from_mjcf(BOXES_MJCF)


# ----------------------------------------------------------------------------------------------------------------
# structure and FK


def test_structure_follows_the_model(boxes, boxes_model):
    assert boxes.root_link == "base"
    # MuJoCo's joint order, the root's free joint excluded.
    assert boxes.joint_names == ["a_hinge", "a_tip_hinge", "a_tip_slide", "b_slide"]
    # every body with a collision geom, in model order; "spacer" (sites only) is not a link
    assert boxes.link_names == ["base", "finger_a", "finger_a_tip", "finger_b"]
    lim = np.array([boxes_model.jnt_range[boxes_model.joint(n).id] for n in boxes.joint_names])
    np.testing.assert_allclose(boxes.joint_limits.numpy(), lim, rtol=0, atol=1e-7)
    # the default bank oversamples N = 1024 by BANK_OVERSAMPLE = 4 (App. A-b: each frame resamples N of it)
    assert BANK_OVERSAMPLE == 4 and boxes.n_points == 1024 and boxes.bank_size == 4096
    assert boxes.bank_points.shape == (4096, 3) and boxes.bank_points.dtype == torch.float32
    assert boxes.bank_links.shape == (4096,) and boxes.bank_links.dtype == torch.long
    assert len(boxes.link_meshes) == 4


def test_link_transforms_match_mujoco(boxes, boxes_model):
    q = random_q(boxes, 100, seed=1)
    ours = boxes.link_transforms(torch.tensor(q, dtype=torch.float32)).double().numpy()
    ref = mujoco_relative_poses(boxes_model, q, boxes.joint_names, "base", boxes.link_names, seed=2)
    assert ours.shape == (100, 4, 4, 4)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-5)


RIGID_MJCF = """<mujoco><worldbody><body name="base"><geom type="box" size="0.02 0.03 0.04"/>
<body name="tip" pos="0 0 0.1" euler="0.3 0 0"><geom type="sphere" size="0.02"/></body></body></worldbody></mujoco>"""


def test_fast_fk_of_a_tree_without_joints():
    """A rigid end effector (no joint below the root): q is (B, 0); its links stay where the model puts them."""
    ee = EndEffector.from_mjcf(RIGID_MJCF)
    q = torch.zeros(3, 0)
    T = ee.link_transforms(q)
    torch.testing.assert_close(T, ee._link_transforms_pk(q), rtol=0, atol=1e-6)
    model = mujoco.MjModel.from_xml_string(RIGID_MJCF)
    ref = mujoco_relative_poses(model, np.zeros((3, 0)), [], "base", ee.link_names)
    np.testing.assert_allclose(T.double().numpy(), ref, rtol=0, atol=1e-6)
    assert ee.point_cloud(q).shape == (3, 1024, 3)


@pytest.mark.parametrize("which", ["boxes", "primitives", "gr1_right", "inspire/left", "robotiq_2f85/right"])
def test_fast_fk_equals_pytorch_kinematics_and_its_gradient(which, boxes):
    """link_transforms (the coordinate-plane FK) against pytorch-kinematics' Chain on the same tree, in float64 (the
    chain's constants rounded through float32 once, so 1e-6): the transforms and the gradient of a function of them
    with respect to q (a sign or axis slip in the Rodrigues terms or the composition order is O(1) off), for
    revolute, prismatic and multi-joint bodies."""
    from gala_exp import embodiments

    if which == "boxes":
        ee = boxes
    elif which == "primitives":
        ee = EndEffector.from_mjcf(PRIMITIVES_MJCF)
    elif which == "gr1_right":
        ee = embodiments.get("gr1_fourier").end_effector("right")
    else:
        ee = embodiments.get(which.split("/")[0]).end_effector(which.split("/")[1])
    e64 = ee.to(dtype=torch.float64)
    q = torch.tensor(random_q(ee, 7, seed=40), dtype=torch.float64, requires_grad=True)
    fast, ref = e64.link_transforms(q), e64._link_transforms_pk(q)
    torch.testing.assert_close(fast, ref, rtol=0, atol=1e-6)
    w = torch.randn(fast.shape, dtype=torch.float64, generator=torch.Generator().manual_seed(0))
    (g_fast,) = torch.autograd.grad((fast * w).sum(), q)
    (g_ref,) = torch.autograd.grad((e64._link_transforms_pk(q) * w).sum(), q)
    torch.testing.assert_close(g_fast, g_ref, rtol=1e-5, atol=1e-6)


def test_primitive_chain_fk_matches_mujoco():
    ee = EndEffector.from_mjcf(PRIMITIVES_MJCF)
    model = mujoco.MjModel.from_xml_string(PRIMITIVES_MJCF)
    q = random_q(ee, 100, seed=3)
    ours = ee.link_transforms(torch.tensor(q, dtype=torch.float32)).double().numpy()
    ref = mujoco_relative_poses(model, q, ee.joint_names, "root", ee.link_names)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-5)


# ----------------------------------------------------------------------------------------------------------------
# banks (eq. 17)


def test_link_areas_are_the_analytic_box_areas(boxes):
    expect = [sum(box_area(h) for h in BOX_HALF[n]) for n in boxes.link_names]
    np.testing.assert_allclose(boxes.link_areas.double().numpy(), expect, rtol=1e-5)


def test_bank_counts_are_proportional_to_area(boxes):
    areas = np.array([sum(box_area(h) for h in BOX_HALF[n]) for n in boxes.link_names])
    counts = np.bincount(boxes.bank_links.numpy(), minlength=boxes.num_links)
    assert counts.sum() == boxes.bank_size and (counts >= 1).all()
    np.testing.assert_array_equal(counts, boxes.bank_counts.numpy())
    quota = boxes.bank_size * areas / areas.sum()
    assert np.all(np.abs(counts - quota) < 1.0)  # largest remainder: within one seat of the exact quota


def test_largest_remainder_ties_and_minimum_one():
    # three equal boxes, 10 points -> quotas 3.33 each: the one extra seat goes to the first link
    xml = """<mujoco><worldbody><body name="r">
      <geom type="box" size="0.01 0.01 0.01"/>
      <body name="a" pos="0.1 0 0"><joint type="hinge"/><geom type="box" size="0.01 0.01 0.01"/></body>
      <body name="b" pos="0.2 0 0"><joint type="hinge"/><geom type="box" size="0.01 0.01 0.01"/></body>
    </body></worldbody></mujoco>"""
    ee = EndEffector.from_mjcf(xml, n_points=10, bank_size=10)
    assert ee.bank_counts.tolist() == [4, 3, 3]
    # a tiny link still gets its one point, taken back from the most over-served link
    xml = """<mujoco><worldbody><body name="r">
      <geom type="box" size="0.05 0.05 0.05"/>
      <body name="a" pos="0.1 0 0"><joint type="hinge"/><geom type="box" size="0.01 0.01 0.01"/></body>
      <body name="b" pos="0.2 0 0"><joint type="hinge"/><geom type="box" size="1e-4 1e-4 1e-4" mass="1"/></body>
    </body></worldbody></mujoco>"""
    # quotas 9.62, 0.38, 0.00 -> floors 9, 1, 1 overshoot by one, taken from the first
    assert EndEffector.from_mjcf(xml, n_points=10, bank_size=10).bank_counts.tolist() == [8, 1, 1]


def test_bank_points_lie_on_link_boxes(boxes, boxes_model):
    """Bank points (link frame) lie on a collision box of their link, placed by MuJoCo's geom_pos/geom_quat."""
    m = boxes_model
    for l, link in enumerate(boxes.link_names):
        pts = boxes.bank_points[boxes.bank_links == l].double().numpy()
        best = np.full(len(pts), np.inf)
        for g in range(m.ngeom):
            if m.body(int(m.geom_bodyid[g])).name != link or m.geom_contype[g] == m.geom_conaffinity[g] == 0:
                continue
            R = Rotation.from_quat(m.geom_quat[g][[1, 2, 3, 0]]).as_matrix()
            best = np.minimum(best, surface_distance("box", m.geom_size[g], (pts - m.geom_pos[g]) @ R))
        assert best.max() < 2e-6, link
        # and on the merged link mesh's vertices' bounding box (the mesh is what was sampled)
        lo, hi = boxes.link_meshes[l].bounds
        assert (pts >= lo - 1e-9).all() and (pts <= hi + 1e-9).all()


# ----------------------------------------------------------------------------------------------------------------
# clouds (eq. 18-19)


def test_point_cloud_lies_on_posed_boxes(boxes, boxes_model):
    q = random_q(boxes, 8, seed=4)
    cloud, links = boxes.point_cloud(torch.tensor(q, dtype=torch.float32), return_links=True)
    assert cloud.shape == (8, 1024, 3) and cloud.dtype == torch.float32 and links.shape == (8, 1024)
    assert_on_geoms(boxes_model, boxes, q, cloud.double().numpy(), links.numpy())
    # the visual-only geom (0.3 m below the palm) gets no points
    assert torch.linalg.vector_norm(cloud, dim=-1).max() < 0.15


def test_point_cloud_lies_on_posed_primitives():
    ee = EndEffector.from_mjcf(PRIMITIVES_MJCF)
    model = mujoco.MjModel.from_xml_string(PRIMITIVES_MJCF)
    q = random_q(ee, 4, seed=5)
    cloud, links = ee.point_cloud(torch.tensor(q, dtype=torch.float32), return_links=True)
    # tessellated primitives: within 1 % of their radius of the analytic surface
    assert_on_geoms(model, ee, q, cloud.double().numpy(), links.numpy())


def test_visual_group_selects_only_visual_geoms(boxes_model):
    ee = EndEffector.from_mjcf(BOXES_MJCF, mesh_group="visual")
    assert ee.link_names == ["base"]
    np.testing.assert_allclose(float(ee.link_areas[0]), box_area((0.05, 0.05, 0.05)), rtol=1e-5)
    cloud = ee.point_cloud(torch.zeros(1, 4)).double().numpy()[0]
    # the visual box sits 0.3 m below the base origin, in the base frame: its centre is at z = -0.3
    assert np.abs(cloud.mean(0) - [0, 0, -0.3]).max() < 0.01


def test_deterministic_and_subsampled_clouds(boxes, boxes_model):
    q = torch.tensor(random_q(boxes, 3, seed=6), dtype=torch.float32)
    # bank_size == n_points: the deterministic special case, the whole posed bank in bank order
    exact = EndEffector.from_mjcf(BOXES_MJCF, bank_size=1024)
    torch.testing.assert_close(exact.point_cloud(q), exact.point_cloud(q), rtol=0, atol=0)
    torch.testing.assert_close(exact.point_cloud(q), exact.posed_bank(q), rtol=0, atol=0)
    # with_bank re-samples the bank exactly as a build with those arguments would
    torch.testing.assert_close(boxes.with_bank(1024, 1024).bank_points, exact.bank_points, rtol=0, atol=0)
    assert boxes.with_bank(1024) is boxes and boxes.with_bank(256, 512) is boxes.with_bank(256, 512)

    big = EndEffector.from_mjcf(BOXES_MJCF, n_points=256, bank_size=2048, seed=1)
    assert big.bank_points.shape == (2048, 3)
    a = big.point_cloud(q, torch.Generator().manual_seed(0))
    b = big.point_cloud(q, torch.Generator().manual_seed(0))
    c = big.point_cloud(q, torch.Generator().manual_seed(1))
    assert a.shape == (3, 256, 3)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, c)
    # a subsample of the full posed bank: every point is one of the bank's posed points
    full = EndEffector.from_mjcf(BOXES_MJCF, n_points=2048, bank_size=2048, seed=1).point_cloud(q)
    torch.testing.assert_close(full, big.posed_bank(q), rtol=0, atol=0)
    d = torch.cdist(a.double(), full.double()).min(dim=-1).values
    assert float(d.max()) < 1e-7


def test_seed_changes_the_bank_and_builds_are_cached(boxes):
    assert EndEffector.from_mjcf(BOXES_MJCF) is boxes
    other = EndEffector.from_mjcf(BOXES_MJCF, seed=7)
    assert other is not boxes
    assert not torch.equal(other.bank_points, boxes.bank_points)
    clear_cache()
    rebuilt = EndEffector.from_mjcf(BOXES_MJCF)
    assert rebuilt is not boxes
    torch.testing.assert_close(rebuilt.bank_points, boxes.bank_points, rtol=0, atol=0)  # same seed, same bank


def test_to_returns_a_converted_copy(boxes):
    q = torch.tensor(random_q(boxes, 2, seed=8))
    e64 = boxes.to("cpu", torch.float64)
    assert e64 is not boxes and e64.dtype == torch.float64 and boxes.dtype == torch.float32
    assert e64.device == torch.device("cpu") and e64.bank_points.dtype == torch.float64
    assert boxes.to("cpu") is boxes
    # the same generator seed draws the same subset in either dtype
    torch.testing.assert_close(e64.point_cloud(q, torch.Generator().manual_seed(0)).float(),
                               boxes.point_cloud(q.float(), torch.Generator().manual_seed(0)), rtol=0, atol=1e-6)


@pytest.mark.parametrize("draw", ["uniform", "stratified"])
def test_point_cloud_is_differentiable_in_q(draw, boxes):
    e64 = boxes.to(dtype=torch.float64)
    q = torch.tensor(random_q(boxes, 2, seed=9), dtype=torch.float64, requires_grad=True)
    sub = torch.arange(0, 1024, 37)  # a few points keep the numerical Jacobian cheap
    # one fixed subset for every evaluation gradcheck makes (a fresh generator, same seed, each call)
    assert torch.autograd.gradcheck(
        lambda x: e64.point_cloud(x, torch.Generator().manual_seed(0), draw=draw)[:, sub], (q,), eps=1e-6, atol=1e-6)


# ----------------------------------------------------------------------------------------------------------------
# the per-frame resample (App. A-b: "resample the resulting set"). These use the default build, the way the
# registry builds its end effectors, and find each point's link by its posed bank point, so that they also run (and
# fail) on the bank == N default this replaced.


def _posed_union(ee: EndEffector, q: np.ndarray):
    """The link meshes posed at q (J,), merged: the surface an area-uniform sampler should cover."""
    T = ee.to(dtype=torch.float64).link_transforms(torch.as_tensor(q, dtype=torch.float64)[None])[0].numpy()
    meshes = [m.copy() for m in ee.link_meshes]
    for m, T_l in zip(meshes, T):
        m.apply_transform(T_l)
    return trimesh.util.concatenate(meshes)


def _chamfer(a, b) -> float:
    from gala_exp.geometry.chamfer import chamfer_distance

    return float(chamfer_distance(torch.as_tensor(np.asarray(a, dtype=np.float64))[None],
                                  torch.as_tensor(np.asarray(b, dtype=np.float64))[None]))


def _cloud_links(ee: EndEffector, q: torch.Tensor, cloud: torch.Tensor) -> torch.Tensor:
    """(B, N) link of every cloud point: the link of the posed bank point it is (distance ~0)."""
    T = ee.link_transforms(q)[:, ee.bank_links]  # (B, M, 4, 4)
    posed = (T[..., :3, :3] @ ee.bank_points[None, :, :, None]).squeeze(-1) + T[..., :3, 3]
    d, idx = torch.cdist(cloud.double(), posed.double()).min(dim=-1)
    assert float(d.max()) < 1e-6  # every point is a posed bank point
    return ee.bank_links[idx]


def _gr1_right():
    from gala_exp import embodiments

    return embodiments.get("gr1_fourier").end_effector("right")


@pytest.mark.parametrize("draw", ["uniform", "stratified"])
@pytest.mark.parametrize("which", ["boxes", "gr1_right"])
def test_same_joints_give_different_points_of_the_same_distribution(which, draw, boxes):
    """(a) Two frames with the same joints show different points, drawn like an area-uniform sample of the posed
    surface: their Chamfer distance to a dense sampling of it matches that of independent trimesh samples of N."""
    ee = boxes if which == "boxes" else _gr1_right()
    N = ee.n_points
    q = random_q(ee, 1, seed=20)
    frames = ee.point_cloud(torch.tensor(q, dtype=torch.float32).expand(6, -1), torch.Generator().manual_seed(0),
                            draw=draw)
    assert frames.shape == (6, N, 3)
    for i in range(1, 6):
        assert not torch.equal(frames[0], frames[i])
        # distinct subsets: with M = 4N two frames share about N/4 points, never all of them
        shared = (torch.cdist(frames[0].double(), frames[i].double()).min(dim=-1).values < 1e-9).float().mean()
        assert 0.15 < float(shared) < 0.35, float(shared)

    union = _posed_union(ee, q[0])
    rng = np.random.default_rng(1)
    dense = trimesh.sample.sample_surface(union, 32768, seed=rng)[0]
    ideal = [trimesh.sample.sample_surface(union, N, seed=rng)[0] for _ in range(6)]
    to_dense = np.array([_chamfer(c, dense) for c in frames.double().numpy()])
    ideal_to_dense = np.array([_chamfer(c, dense) for c in ideal])
    ratio = to_dense / ideal_to_dense.mean()  # ~1 +- 0.04 measured
    assert np.all((ratio > 0.85) & (ratio < 1.15)), ratio
    # ... and similar to each other (same distribution)
    assert to_dense.max() / to_dense.min() < 1.25, to_dense


def _stratum_bounds(ee: EndEffector) -> tuple[np.ndarray, np.ndarray]:
    """Per link, from the bank's counts alone: the strata inside it (a fixed point each) and the strata that
    straddle one of its boundaries (at most one point each)."""
    k = ee.bank_size // ee.n_points
    ends = np.cumsum(ee.bank_counts.numpy())
    starts = ends - ee.bank_counts.numpy()
    inside = np.maximum(0, ends // k - (-(-starts // k)))  # strata [k s, k s + k) within [start, end)
    straddle = (starts % k != 0).astype(int) + (ends % k != 0).astype(int)
    return inside, straddle


@pytest.mark.parametrize("which", ["boxes", "gr1_right"])
def test_per_link_counts_follow_link_area(which, boxes):
    """(b) Per-link counts of a resampled cloud are N A_l / A within a binomial tolerance (the hypergeometric draw
    from an area-allocated bank is narrower than an independent area-weighted sample's binomial), and do change
    from draw to draw: the cloud is resampled, not the fixed allocation."""
    ee = boxes if which == "boxes" else _gr1_right()
    N = ee.n_points
    p = (ee.link_areas.double() / ee.link_areas.double().sum()).numpy()
    q = torch.tensor(random_q(ee, 1, seed=21), dtype=torch.float32)
    seen = []
    for seed in range(5):
        cloud = ee.point_cloud(q, torch.Generator().manual_seed(seed))
        counts = np.bincount(_cloud_links(ee, q, cloud)[0].numpy(), minlength=ee.num_links)
        assert counts.sum() == N
        sigma = np.sqrt(N * p * (1 - p))
        # 5 sigma, plus the largest-remainder rounding (< 1 bank seat, N / M points) and the one-point minimum
        slack = 5 * sigma + 1 + N / ee.bank_size
        assert np.all(np.abs(counts - N * p) <= slack), (seed, counts, N * p)
        seen.append(tuple(counts))
    assert len(set(seen)) > 1, seen
    # return_links reports the same links
    got, links = ee.point_cloud(q, torch.Generator().manual_seed(4), return_links=True)
    assert torch.equal(got, cloud) and torch.equal(links, _cloud_links(ee, q, cloud))


@pytest.mark.parametrize("which", ["boxes", "gr1_right"])
def test_stratified_per_link_counts_follow_link_area(which, boxes):
    """(b') The stratified draw gives link l exactly its strata inside it, plus at most one point per stratum across
    one of its boundaries; so its count is N A_l / A up to the rounding of eq. 17's allocation and those strata
    (a uniform subset's counts scatter by sqrt(N p (1 - p)) around it). The mean count over many clouds is exactly
    N N_l / M, the inclusion probability times the bank's count."""
    ee = boxes if which == "boxes" else _gr1_right()
    N, M = ee.n_points, ee.bank_size
    p = (ee.link_areas.double() / ee.link_areas.double().sum()).numpy()
    inside, straddle = _stratum_bounds(ee)
    q = torch.tensor(random_q(ee, 1, seed=21), dtype=torch.float32)
    for seed in range(5):
        cloud = ee.point_cloud(q, torch.Generator().manual_seed(seed), draw="stratified")
        counts = np.bincount(_cloud_links(ee, q, cloud)[0].numpy(), minlength=ee.num_links)
        assert counts.sum() == N
        assert np.all((counts >= inside) & (counts <= inside + straddle)), (seed, counts, inside, straddle)
        # against the areas: the largest-remainder rounding (< 1 bank seat, N / M points) and the boundaries
        assert np.all(np.abs(counts - N * p) <= 1 + N / M + straddle), (seed, counts, N * p)
    # return_links reports the same links
    got, links = ee.point_cloud(q, torch.Generator().manual_seed(4), return_links=True, draw="stratified")
    assert torch.equal(got, cloud) and torch.equal(links, _cloud_links(ee, q, cloud))
    # the mean per-link count over 4,000 clouds: N N_l / M (each straddling stratum's link is a draw)
    many = ee.stratified_indices(4000, torch.Generator().manual_seed(9))
    mean = np.stack([np.bincount(r, minlength=ee.num_links) for r in ee.bank_links[many].numpy()]).mean(0)
    want = N * ee.bank_counts.double().numpy() / M
    sd = np.sqrt(straddle * 0.25 / 4000)  # a straddling stratum's share is a Bernoulli of variance <= 1/4
    assert np.all(np.abs(mean - want) <= 5 * sd + 1e-9), (mean, want)


@pytest.mark.parametrize("seed", range(5))
def test_stratified_draw_takes_each_bank_point_with_probability_one_in_k(seed):
    """The per-frame draw's distribution: one index per stratum, inside it; each bank point's inclusion frequency
    over many clouds is 1/k (chi-square against the uniform, p > 1e-4 for five seeds), as for a uniform subset of
    N of M; and a point's neighbour in its stratum is never drawn with it."""
    from scipy import stats

    for n_points, bank in ((64, 256), (60, 180), (32, 256)):  # k = 4 (2-bit fields), 3 (randint), 8 (3-bit)
        ee = EndEffector.from_mjcf(BOXES_MJCF, n_points=n_points, bank_size=bank)
        k, draws = bank // n_points, 3000
        idx = ee.stratified_indices(draws, torch.Generator().manual_seed(seed))
        assert idx.shape == (draws, n_points) and idx.dtype == torch.int64
        assert torch.equal(idx // k, torch.arange(n_points).expand(draws, -1))  # column s inside stratum s
        freq = np.bincount(idx.reshape(-1).numpy(), minlength=bank)
        chi2 = ((freq - draws / k) ** 2 / (draws / k)).sum()
        assert stats.chi2.sf(chi2, bank - n_points) > 1e-4, (n_points, bank, chi2)  # N strata: M - N dof
        within = (idx % k).reshape(-1).numpy()  # the offset inside the stratum: uniform on 0..k-1
        assert stats.chisquare(np.bincount(within, minlength=k)).pvalue > 1e-4


@pytest.mark.parametrize("which", ["boxes", "gr1_right"])
def test_posing_the_drawn_points_equals_posing_the_bank_and_gathering(which, boxes):
    """pose_bank_points (link by link, the straddling strata by their own links) gives what posing the whole bank
    and gathering the drawn points gives, on models with strata across link boundaries; point_cloud(draw=
    "stratified") is that (its compiled posing, to float rounding); an M that is not a multiple of N, or an
    unknown draw, is refused."""
    ee = (boxes if which == "boxes" else _gr1_right()).to(dtype=torch.float64)
    inside, straddle = _stratum_bounds(ee)
    assert straddle.sum() > 0  # the case worth testing is present
    q = torch.tensor(random_q(ee, 5, seed=30), dtype=torch.float64)
    idx = ee.stratified_indices(5, torch.Generator().manual_seed(0))
    want = torch.gather(ee.posed_bank(q), 1, idx[..., None].expand(-1, -1, 3))
    torch.testing.assert_close(ee.pose_bank_points(ee.link_transforms(q), idx), want, rtol=0, atol=1e-12)
    cloud = ee.point_cloud(q, torch.Generator().manual_seed(0), draw="stratified")
    torch.testing.assert_close(cloud, ee.pose_bank_points(ee.link_transforms(q), ee.stratified_indices(
        5, torch.Generator().manual_seed(0))), rtol=0, atol=1e-12)  # compiled there: float rounding
    with pytest.raises(ValueError, match="multiple"):
        ee.with_bank(ee.n_points, 3 * ee.n_points + 1).point_cloud(q, draw="stratified")
    with pytest.raises(ValueError, match="draw must be one of"):
        ee.point_cloud(q, draw="fps")


@pytest.mark.parametrize("draw", ["uniform", "stratified"])
@pytest.mark.parametrize("which", ["boxes", "gr1_fourier/right", "robotiq_2f85/right", "inspire/right",
                                   "panda_gripper/right"])
def test_copy_the_start_floor_is_an_independent_resamples(which, draw, boxes):
    """(c) A robot pair that did not move has a copy-the-start Chamfer > 0, close to what two independent
    area-uniform samples of the same surface give (as a human pair resampled from its mesh has): (1 - 1/4) of it
    with a 4N bank (measured 0.74-0.79), where a bank of N gave exactly 0."""
    from gala_exp import embodiments

    ee = boxes if which == "boxes" else embodiments.get(which.split("/")[0]).end_effector(which.split("/")[1])
    N = ee.n_points
    q = random_q(ee, 1, seed=22)
    pair = ee.point_cloud(torch.tensor(q, dtype=torch.float32).expand(8, -1), torch.Generator().manual_seed(3),
                          draw=draw)
    floors = np.array([_chamfer(pair[2 * i], pair[2 * i + 1]) for i in range(4)])
    assert np.all(floors > 0)
    union = _posed_union(ee, q[0])
    rng = np.random.default_rng(2)
    indep = np.array([_chamfer(trimesh.sample.sample_surface(union, N, seed=rng)[0],
                               trimesh.sample.sample_surface(union, N, seed=rng)[0]) for _ in range(4)])
    ratio = floors.mean() / indep.mean()
    assert 0.6 < ratio < 0.9, ratio


def test_same_generator_seed_same_clouds_other_seed_other_clouds(boxes):
    """(d) Determinism comes from the generator: the same seed gives identical clouds, another seed others."""
    q = torch.tensor(random_q(boxes, 4, seed=23), dtype=torch.float32)
    a = boxes.point_cloud(q, torch.Generator().manual_seed(5))
    b = boxes.point_cloud(q, torch.Generator().manual_seed(5))
    c = boxes.point_cloud(q, torch.Generator().manual_seed(6))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    for i in range(4):
        assert not torch.equal(a[i], c[i])
    # one generator, two calls: the second call's draws continue the stream (fresh points, reproducible)
    g = torch.Generator().manual_seed(5)
    first, second = boxes.point_cloud(q, g), boxes.point_cloud(q, g)
    torch.testing.assert_close(first, a, rtol=0, atol=0)
    assert not torch.equal(first, second)


# ----------------------------------------------------------------------------------------------------------------
# files, URDF, errors


def _write_box_stl(path: Path, extents) -> None:
    trimesh.creation.box(extents=extents).export(path)


def test_mjcf_file_with_meshdir_and_missing_file(tmp_path):
    (tmp_path / "assets").mkdir()
    _write_box_stl(tmp_path / "assets" / "part.stl", (0.02, 0.04, 0.06))
    xml = """<mujoco><compiler meshdir="assets"/>
      <asset><mesh name="part" file="part.stl"/></asset>
      <worldbody><body name="r"><geom name="g0" type="mesh" mesh="part" pos="0.1 0 0" quat="0.7 0.7 0 0"/>
        <body name="c" pos="0 0 0.1"><joint name="h" type="hinge" axis="0 0 1"/>
          <geom name="g1" type="mesh" mesh="part"/></body></body></worldbody></mujoco>"""
    f = tmp_path / "model.xml"
    f.write_text(xml)
    ee = EndEffector.from_mjcf(f)
    np.testing.assert_allclose(ee.link_areas.double().numpy(), [box_area((0.01, 0.02, 0.03))] * 2, rtol=1e-5)
    assert ee.joint_limits[0].tolist() == [-math.inf, math.inf]  # an unlimited hinge
    cloud, links = ee.point_cloud(torch.tensor([[0.5]]), return_links=True)
    cloud, links = cloud.double().numpy()[0], links.numpy()[0]
    model = mujoco.MjModel.from_xml_path(str(f))
    poses = mujoco_geom_poses(model, np.array([[0.5]]), ["h"], "r")
    # each link's points lie on its box-shaped mesh as MuJoCo placed it (MuJoCo re-centres and may re-orient a mesh;
    # the geom frame it reports carries that, and the mesh's vertices give the box's half extents in that frame)
    half = np.abs(model.mesh_vert).max(axis=0)
    np.testing.assert_allclose(np.sort(half), [0.01, 0.02, 0.03], rtol=1e-6)
    for l in range(2):
        pts = cloud[links == l]
        T = poses[f"g{l}"][0]
        local = (pts - T[:3, 3]) @ T[:3, :3]
        assert surface_distance("box", half, local).max() < 2e-6

    # text with relative paths: needs base_dir
    with pytest.raises(ValueError, match="base_dir"):
        EndEffector.from_mjcf(xml)
    assert EndEffector.from_mjcf(xml, base_dir=tmp_path).num_links == 2
    (tmp_path / "assets" / "part.stl").unlink()
    clear_cache()  # the cache is keyed by the model file, not by its mesh files
    with pytest.raises(FileNotFoundError, match="part.stl"):
        EndEffector.from_mjcf(f)


URDF = """<robot name="stand">
  <mujoco><compiler fusestatic="false" discardvisual="false" balanceinertia="true"/></mujoco>
  <link name="base">
    <inertial><mass value="1"/><inertia ixx="1e-3" iyy="1e-3" izz="1e-3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.01" rpy="0.1 0.2 0.3"/><geometry><box size="0.08 0.06 0.02"/></geometry></collision>
  </link>
  <link name="l1">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.02" rpy="0 0 0"/><geometry><box size="0.02 0.02 0.04"/></geometry></collision>
  </link>
  <link name="l2">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0.01 0 0.015" rpy="0.5 -0.2 0.1"/>
      <geometry><box size="0.01 0.02 0.03"/></geometry></collision>
  </link>
  <link name="l3">
    <inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.01 0.01 0.01"/></geometry></collision>
    <visual><geometry><box size="0.5 0.5 0.5"/></geometry></visual>
  </link>
  <link name="tip">
    <inertial><mass value="0.01"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.005 0.005 0.005"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="l1"/><child link="l2"/><origin xyz="0 0 0.04" rpy="0.3 0 0"/><axis xyz="0 1 1"/>
    <limit lower="-0.01" upper="0.02" effort="1" velocity="1"/>
  </joint>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="l1"/><origin xyz="0.02 0.01 0.02" rpy="0.4 -0.3 1.2"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="l3"/><origin xyz="-0.03 0 0.02" rpy="0 1.0 0"/><axis xyz="1 0 0"/>
  </joint>
  <joint name="weld" type="fixed">
    <parent link="l2"/><child link="tip"/><origin xyz="0 0 0.03" rpy="0 0 0.7"/>
  </joint>
</robot>"""

URDF_BOXES = {  # link -> (origin xyz, rpy, full size) of its collision box, as written above
    "base": ((0, 0, 0.01), (0.1, 0.2, 0.3), (0.08, 0.06, 0.02)),
    "l1": ((0, 0, 0.02), (0, 0, 0), (0.02, 0.02, 0.04)),
    "l2": ((0.01, 0, 0.015), (0.5, -0.2, 0.1), (0.01, 0.02, 0.03)),
    "l3": ((0, 0, 0), (0, 0, 0), (0.01, 0.01, 0.01)),
    "tip": ((0, 0, 0), (0, 0, 0), (0.005, 0.005, 0.005)),
}


def test_urdf_matches_mujoco_and_lies_on_boxes(tmp_path):
    f = tmp_path / "stand.urdf"
    f.write_text(URDF)
    ee = EndEffector.from_urdf(f)
    assert ee.root_link == "base"
    assert ee.joint_names == ["slide", "hinge", "spin"]  # the file's <joint> order, fixed joints left out
    assert ee.link_names == ["base", "l1", "l2", "tip", "l3"]  # depth-first, children in file order
    np.testing.assert_allclose(ee.joint_limits.numpy(), [[-0.01, 0.02], [-1, 1.5], [-math.inf, math.inf]])
    model = mujoco.MjModel.from_xml_path(str(f))  # MuJoCo compiles the same URDF
    q = random_q(ee, 100, seed=10)
    ours = ee.link_transforms(torch.tensor(q, dtype=torch.float32)).double().numpy()
    ref = mujoco_relative_poses(model, q, ee.joint_names, "base", ee.link_names)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-5)

    cloud, links = ee.point_cloud(torch.tensor(q[:4], dtype=torch.float32), return_links=True)
    cloud, links = cloud.double().numpy(), links.numpy()
    for b in range(4):
        for l, link in enumerate(ee.link_names):
            xyz, rpy, size = URDF_BOXES[link]
            box_in_link = np.eye(4)
            box_in_link[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # URDF rpy: extrinsic x, y, z
            box_in_link[:3, 3] = xyz
            T = ref[b, l] @ box_in_link
            local = (cloud[b, links[b] == l] - T[:3, 3]) @ T[:3, :3]
            assert surface_distance("box", np.array(size) / 2, local).max() < 2e-6
    np.testing.assert_allclose(ee.link_areas.double().numpy(),
                               [box_area(np.array(URDF_BOXES[n][2]) / 2) for n in ee.link_names], rtol=1e-5)
    # the visual group: only l3 has a visual element
    assert EndEffector.from_urdf(f, mesh_group="visual").link_names == ["l3"]


def test_urdf_subtree_root_and_mesh_files(tmp_path):
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    _write_box_stl(tmp_path / "pkg" / "meshes" / "m.stl", (0.02, 0.02, 0.02))
    urdf = URDF.replace('<box size="0.01 0.02 0.03"/>', '<mesh filename="package://pkg/meshes/m.stl" scale="1 2 3"/>')
    (tmp_path / "urdf").mkdir()
    f = tmp_path / "urdf" / "m.urdf"
    f.write_text(urdf)
    ee = EndEffector.from_urdf(f, root="l1")
    assert ee.root_link == "l1" and ee.joint_names == ["slide"] and ee.link_names == ["l1", "l2", "tip"]
    np.testing.assert_allclose(float(ee.link_areas[1]), box_area((0.01, 0.02, 0.03)), rtol=1e-5)
    (tmp_path / "pkg" / "meshes" / "m.stl").unlink()
    clear_cache()
    with pytest.raises(FileNotFoundError, match="m.stl"):
        EndEffector.from_urdf(f)


def test_clear_errors(boxes):
    with pytest.raises(KeyError, match="finger_a_tip"):  # names what is available
        EndEffector.from_mjcf(BOXES_MJCF, links=["finger_a", "nope"])
    with pytest.raises(KeyError, match="root body 'nope'"):
        EndEffector.from_mjcf(BOXES_MJCF, root="nope")
    with pytest.raises(ValueError, match="no collision geometry"):
        EndEffector.from_mjcf(BOXES_MJCF, links=["spacer"])
    with pytest.raises(ValueError, match="mesh_group"):
        EndEffector.from_mjcf(BOXES_MJCF, mesh_group="render")
    with pytest.raises(ValueError, match=r"J=4 .*a_hinge.*b_slide"):
        boxes.point_cloud(torch.zeros(2, 3))
    with pytest.raises(ValueError, match="shape"):
        boxes.link_transforms(torch.zeros(4))
    with pytest.raises(ValueError, match="non-finite"):
        boxes.point_cloud(torch.full((1, 4), float("nan")))
    with pytest.raises(FileNotFoundError):
        EndEffector.from_mjcf("/nonexistent/model.xml")
    with pytest.raises(ValueError, match="bank_size"):
        EndEffector.from_mjcf(BOXES_MJCF, n_points=2, bank_size=2)


def test_explicit_links_subset(boxes):
    ee = EndEffector.from_mjcf(BOXES_MJCF, links=["finger_b", "finger_a"])
    assert ee.link_names == ["finger_b", "finger_a"]
    q = torch.tensor(random_q(boxes, 5, seed=11), dtype=torch.float32)
    torch.testing.assert_close(ee.link_transforms(q), boxes.link_transforms(q)[:, [3, 1]])


# ----------------------------------------------------------------------------------------------------------------
# every robosuite end effector the registry uses, against MuJoCo on the same (repaired) MJCF


def _robosuite_model(embodiment: str, side: str):
    from gala_exp.embodiments import robotiq
    from gala_exp.embodiments.registry import robosuite_gripper_file

    files = {("robotiq_2f85", "right"): "robotiq_gripper_85.xml", ("panda_gripper", "right"): "panda_gripper.xml",
             ("gr1_fourier", "left"): "fourier_left_hand.xml", ("gr1_fourier", "right"): "fourier_right_hand.xml",
             ("inspire", "left"): "inspire_left_hand.xml", ("inspire", "right"): "inspire_right_hand.xml"}
    path = robosuite_gripper_file(files[(embodiment, side)])
    if embodiment == "robotiq_2f85":
        # independent repair: drop the second declaration of the repeated mesh by text surgery
        text = path.read_text()
        dup = '<mesh name="robotiq_arg2f_base_link" file="meshes/robotiq_85_gripper/robotiq_arg2f_base_link_vis.stl" />'
        assert dup in text
        text = text.replace(dup, "").replace('file="meshes/', f'file="{path.parent}/meshes/')
        text = text.replace("<mujoco model=\"robotiq_gripper_85_model\">",
                            "<mujoco model=\"robotiq_gripper_85_model\"><compiler angle=\"radian\"/>")
        assert robotiq.MODEL_FILE == path.name
        return mujoco.MjModel.from_xml_string(text)
    return mujoco.MjModel.from_xml_path(str(path))


@pytest.mark.parametrize("embodiment,side", [
    ("robotiq_2f85", "right"), ("panda_gripper", "right"), ("gr1_fourier", "left"), ("gr1_fourier", "right"),
    ("inspire", "left"), ("inspire", "right")])
def test_robosuite_end_effectors_match_mujoco(embodiment, side):
    from gala_exp import embodiments

    ee = embodiments.get(embodiment).end_effector(side)
    model = _robosuite_model(embodiment, side)
    movable = [model.joint(j).name for j in range(model.njnt)]
    assert ee.joint_names == movable  # every model joint, MuJoCo's order
    q = random_q(ee, 100, seed=12)
    ours = ee.link_transforms(torch.tensor(q, dtype=torch.float32)).double().numpy()
    ref = mujoco_relative_poses(model, q, ee.joint_names, ee.root_link, ee.link_names)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-5)
    assert ee.point_cloud(torch.tensor(q[:2], dtype=torch.float32)).shape == (2, 1024, 3)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("draw", ["uniform", "stratified"])
@pytest.mark.parametrize("embodiment,side", [("gr1_fourier", "left"), ("inspire", "right"), ("robotiq_2f85", "right")])
def test_compiled_clouds_are_the_torch_paths_and_mujocos(embodiment, side, draw, dtype):
    """On the CPU without a graph, FK and the posing of the drawn points run compiled (gala_exp.geometry._kernels):
    the transforms and clouds are the torch path's (q with a graph) to float rounding, with the same links and
    the same draw (the generator's stream is the torch path's); and every point is its bank point posed by
    MuJoCo's own kinematics of robosuite's model, to 1e-5."""
    from gala_exp import embodiments

    ee = embodiments.get(embodiment).end_effector(side).to(dtype=dtype)
    B, tol = 64, (1e-6 if dtype == torch.float32 else 1e-12)
    q_np = random_q(ee, B, seed=5)
    q = torch.tensor(q_np, dtype=dtype)
    torch.testing.assert_close(ee._kin.compiled(q - ee._ref),
                               ee.link_transforms(q.clone().requires_grad_(True)).detach()[..., :3, :],
                               rtol=0, atol=tol)
    with torch.no_grad():
        fast, links = ee.point_cloud(q, torch.Generator().manual_seed(0), draw=draw, return_links=True)
    slow, slow_links = ee.point_cloud(q.clone().requires_grad_(True), torch.Generator().manual_seed(0), draw=draw,
                                      return_links=True)
    assert slow.requires_grad and not fast.requires_grad
    assert torch.equal(links, slow_links)
    torch.testing.assert_close(fast, slow.detach(), rtol=0, atol=tol)
    # the drawn bank points, as the draw defines them, posed by MuJoCo
    gen = torch.Generator().manual_seed(0)
    if draw == "stratified":
        idx = ee.stratified_indices(B, gen)
    else:
        idx = torch.rand(B, ee.bank_size, generator=gen).topk(ee.n_points, dim=-1, largest=False).indices
    assert torch.equal(ee.bank_links[idx], links)
    model = _robosuite_model(embodiment, side)
    T = mujoco_relative_poses(model, q_np, ee.joint_names, ee.root_link, ee.link_names)  # (B, L, 4, 4)
    T_pt = T[np.arange(B)[:, None], ee.bank_links[idx].numpy()]  # (B, N, 4, 4)
    p = ee.bank_points.double().numpy()[idx.numpy()]
    want = np.einsum("bnij,bnj->bni", T_pt[..., :3, :3], p) + T_pt[..., :3, 3]
    np.testing.assert_allclose(fast.double().numpy(), want, rtol=0, atol=1e-5)
