"""The ego camera's decimated visual meshes (scene.VISUAL_MAX_FACES): the physics is the shipped model's (masses,
inertias, collision geoms and a rollout bit-identical to the undecimated scene's), only visual meshes shrink, and the
cache is reused."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")
mujoco = pytest.importorskip("mujoco")
trimesh = pytest.importorskip("trimesh")
pytest.importorskip("fast_simplification")

from gala_exp.envs.gr1_tabletop import GR1TabletopEnv
from gala_exp.envs.scene import decimated_mesh

TASK = "gala_sim/PnPCanToBoxClose"


def _rollout(env, seed: int, steps: int = 25) -> np.ndarray:
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    home = env.home
    qpos = []
    for _ in range(steps):
        act = {k: v + rng.normal(0.0, 0.05, v.shape) for k, v in home.items()}
        env.step(act)
        qpos.append(np.array(env.scene.sim.data.qpos))
    return np.stack(qpos)


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    import os

    os.environ["GALA_MESH_CACHE"] = str(tmp_path_factory.mktemp("meshes"))
    shipped = GR1TabletopEnv(TASK, render=False, visual_max_faces=None)
    light = GR1TabletopEnv(TASK, render=False)
    yield shipped, light
    shipped.close()
    light.close()
    os.environ.pop("GALA_MESH_CACHE")


def test_decimation_leaves_the_physics_as_shipped(pair):
    shipped, light = pair
    a, b = shipped.scene.sim.model._model, light.scene.sim.model._model
    assert a.nbody == b.nbody and a.ngeom == b.ngeom and a.nmesh == b.nmesh
    np.testing.assert_array_equal(a.body_mass, b.body_mass)
    np.testing.assert_array_equal(a.body_inertia, b.body_inertia)
    np.testing.assert_array_equal(a.body_ipos, b.body_ipos)
    collide = (a.geom_contype != 0) | (a.geom_conaffinity != 0)
    assert collide.any()
    for g in np.flatnonzero(collide):
        np.testing.assert_array_equal(a.geom_size[g], b.geom_size[g])
        if a.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            m = a.geom_dataid[g]
            assert a.mesh_vertnum[m] == b.mesh_vertnum[m] and a.mesh_facenum[m] == b.mesh_facenum[m]
    np.testing.assert_array_equal(_rollout(shipped, 3), _rollout(light, 3))


def test_only_visual_robot_meshes_shrink(pair):
    shipped, light = pair
    a, b = shipped.scene.sim.model._model, light.scene.sim.model._model
    shrunk = 0
    for g in range(a.ngeom):
        if a.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
            continue
        m = a.geom_dataid[g]
        if b.mesh_facenum[m] != a.mesh_facenum[m]:
            assert a.geom_group[g] == 1 and a.geom_contype[g] == 0 and a.geom_conaffinity[g] == 0
            # the budget, or a tenth where quadric decimation stops early (the never-visible waist-roll link's
            # 173,632 faces end at ~11k)
            assert b.mesh_facenum[m] <= max(1000, 0.1 * a.mesh_facenum[m]) and a.mesh_facenum[m] > 1000
            shrunk += 1
    assert shrunk >= 20
    visual = lambda mdl: sum(int(mdl.mesh_facenum[mdl.geom_dataid[g]]) for g in range(mdl.ngeom)
                             if mdl.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH and mdl.geom_group[g] == 1)
    assert visual(b) < 0.25 * visual(a)


def test_decimated_mesh_cache(tmp_path):
    box = trimesh.creation.icosphere(subdivisions=4)  # 5,120 faces
    src = tmp_path / "sphere.stl"
    box.export(src)
    out = decimated_mesh(src, 500, cache=tmp_path / "cache")
    low = trimesh.load(out, force="mesh")
    assert 0 < len(low.faces) <= 500
    # the decimated sphere stays a sphere: every vertex near the unit radius
    r = np.linalg.norm(low.vertices, axis=1)
    assert np.all(np.abs(r - 1.0) < 0.05)
    mtime = out.stat().st_mtime_ns
    assert decimated_mesh(src, 500, cache=tmp_path / "cache") == out and out.stat().st_mtime_ns == mtime
    assert decimated_mesh(src, 10_000, cache=tmp_path / "cache") == src  # within budget: the source itself


def test_the_decimated_scene_renders_like_the_shipped_one(tmp_path, monkeypatch):
    """Frames of the decimated scene against the shipped meshes' frames (the independent reference) at states with
    the arms in view: close on average and nowhere broken (a shredded mesh renders the robot as scattered specks,
    which moves many pixels by most of the range)."""
    monkeypatch.setenv("GALA_MESH_CACHE", str(tmp_path / "meshes"))
    envs = [GR1TabletopEnv(TASK, image_size=128, render=True, visual_max_faces=f) for f in (None, "default")]
    try:
        frames = []
        for env in envs:
            env.reset(seed=4)
            rng = np.random.default_rng(0)
            act = {k: np.array(v, float) for k, v in env.home.items()}
            out = []
            for _ in range(30):  # both arms swing into the view
                act["action.right_arm"] = act["action.right_arm"] + rng.normal(0, 0.04, 7)
                act["action.left_arm"] = act["action.left_arm"] + rng.normal(0, 0.04, 7)
                obs, *_ = env.step(act)
                out.append(obs["video.ego_view"].astype(np.int16))
            frames.append(np.stack(out[9::10]))
        shipped, light = frames
        diff = np.abs(shipped - light)
        assert diff.mean() < 3.0, diff.mean()
        assert (diff.max(-1) > 60).mean() < 0.02, (diff.max(-1) > 60).mean()
    finally:
        for env in envs:
            env.close()
