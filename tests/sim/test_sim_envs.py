"""GR1TabletopEnv on robosuite: the RoboCasa GR-1 observation layout (the fake env's), seeded layouts, success both
ways on teleported states, termination/truncation, gymnasium's env checker and vector envs, the letterboxed upright
ego view against MuJoCo's own renderer, and replay of saved simulator states."""

from __future__ import annotations

import functools
import pickle

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("robosuite")
mujoco = pytest.importorskip("mujoco")

from fake_envs import FakeGR1Env

from gala_exp.envs.gr1_tabletop import EGO_CAMERA, SimEnvFactory, letterbox_rows
from gala_exp.envs.experts import GRASP_OFFSET
from gala_exp.envs.scene import DRAWER_CLOSED_M, DRAWER_OPEN_M, LID_OPEN_RAD
from gala_exp.envs.tasks import TASKS, get_task


def obj_free_qpos(env):
    sc = env.scene
    return sc.sim.model.get_joint_qpos_addr(sc.obj.joints[0])


def teleport_into_receptacle(env, lid: float | None = None, drawer: float | None = None):
    """Put the can upright on the receptacle's floor (centre), optionally set the lid angle or the drawer's
    opening first (the can goes into the drawer where it then is)."""
    sc = env.scene
    if drawer is not None:
        sc.sim.data._data.qpos[sc.drawer_qpos_addr] = drawer
        sc.sim.forward()
    c, rot = sc.receptacle_frame()
    low, _ = sc.receptacle_interior()
    pos = c + rot @ np.array([0.0, 0.0, low[2] + sc.obj_half_height + 0.002])
    a, b = obj_free_qpos(env)
    d = sc.sim.data._data
    d.qpos[a:b] = np.concatenate([pos, [1.0, 0.0, 0.0, 0.0]])
    d.qvel[sc.sim.model.get_joint_qvel_addr(sc.obj.joints[0])[0]:][:6] = 0.0
    if lid is not None:
        d.qpos[sc.lid_qpos_addr] = lid
    sc.sim.forward()


def run_home(env, n):
    out = []
    for _ in range(n):
        out.append(env.step(env.home))
        if out[-1][2] or out[-1][3]:
            break
    return out


def test_registry_and_instructions():
    assert len(TASKS) >= 4 and all(t.startswith("gala_sim/") for t in TASKS)
    assert get_task("PnPCanToBoxClose").close_lid and not get_task("gala_sim/PnPCanFromPlateToBin").close_lid
    assert get_task("gala_sim/PnPCanFromPlateToBin").instruction == "pick the can from the plate and place it in the bin"
    with pytest.raises(KeyError, match="unknown embedded sim task"):
        get_task("gala_sim/Nope")


def test_observation_layout_is_robocasa_gr1(ego_env):
    obs, info = ego_env.reset(seed=0)
    fake, _ = FakeGR1Env(frame=64).reset(seed=0)
    assert set(obs) == set(fake)
    for k, v in fake.items():
        if isinstance(v, str):
            assert isinstance(obs[k], str)
        else:
            assert obs[k].shape == v.shape and obs[k].dtype == v.dtype, k
    assert obs["annotation.human.coarse_action"] == "pick the can from the plate and place it in the bin"
    assert ego_env.observation_space.contains(obs)
    assert set(ego_env.action_space.spaces) == set(FakeGR1Env().action_space.spaces)
    assert info["layout_seed"] == 0 and info["success"] is False


def test_render_false_has_no_camera(plate_env):
    obs, _ = plate_env.reset(seed=0)
    assert "video.ego_view" not in obs and "video.ego_view" not in plate_env.observation_space.spaces
    with pytest.raises(RuntimeError, match="render=False"):
        plate_env.render_ego()


def test_same_seed_same_layout(plate_env):
    plate_env.reset(seed=3)
    a = plate_env.get_sim_state()
    plate_env.reset(seed=4)
    b = plate_env.get_sim_state()
    plate_env.reset(seed=3)
    np.testing.assert_array_equal(plate_env.get_sim_state(), a)
    assert np.abs(a - b).max() > 0.01
    # the can rests on the source, inside its footprint
    sc = plate_env.scene
    src = sc.sim.data.body_xpos[sc.source_body_id]
    assert np.linalg.norm(sc.object_pos()[:2] - src[:2]) < 0.03


def footprint(pos, quat, half):
    """Corners (4, 2) of a z-rotated rectangle of half sizes ``half`` (x, y) at ``pos`` with wxyz ``quat``."""
    yaw = 2 * np.arctan2(quat[3], quat[0])
    c, s = np.cos(yaw), np.sin(yaw)
    corners = np.array([[sx * half[0], sy * half[1]] for sx in (-1, 1) for sy in (-1, 1)])
    return corners @ np.array([[c, s], [-s, c]]) + np.asarray(pos[:2])


@pytest.mark.parametrize("task", list(TASKS))
def test_source_and_receptacle_never_overlap(task):
    """The regions are disjoint by construction (the receptacle sampler's own overlap test is off): 300 draws of
    the samplers' ranges and rotations, rectangles (the plate: its bounding square), 5 mm apart at least."""
    from gala_exp.envs.scene import RECEPTACLE_ROTATION, RECEPTACLE_SIZES, SOURCE_ROTATION, SOURCE_SIZES

    from gala_exp.envs.scene import DrawerCabinet

    spec = get_task(task)
    src_half = SOURCE_SIZES[spec.source][0][:2]
    size = RECEPTACLE_SIZES[spec.receptacle][0]
    rec_half, rec_shift = np.asarray(size[:2]) / 2, np.zeros(2)
    if spec.receptacle == "drawer":  # the cabinet, and its drawer pulled out towards -x (the panel included)
        cab = DrawerCabinet("probe", size=size)
        reach = DRAWER_OPEN_M - (cab.panel_front[0] + cab.size[0] / 2)  # the panel's front face, pulled out
        rec_half = np.array([cab.housing_size[0] / 2 + reach / 2, cab.housing_size[1] / 2])
        rec_shift = np.array([-reach / 2, 0.0])
    rng = np.random.default_rng(0)
    (sx, sy), (rx, ry) = spec.source_region, spec.receptacle_region
    for _ in range(300):
        ys, yr = rng.uniform(*sy), rng.uniform(*ry)
        a, b = rng.uniform(*SOURCE_ROTATION), rng.uniform(*RECEPTACLE_ROTATION)
        s = footprint((rng.uniform(*sx), ys), (np.cos(a / 2), 0, 0, np.sin(a / 2)), src_half)
        c, sn = np.cos(b), np.sin(b)
        centre = np.array([rng.uniform(*rx), yr]) + np.array([[c, -sn], [sn, c]]) @ rec_shift
        r = footprint(centre, (np.cos(b / 2), 0, 0, np.sin(b / 2)), rec_half)
        assert s[:, 1].max() < r[:, 1].min() - 0.005
        if spec.distractor is not None:  # the distractor (a circle) keeps clear of both
            (dx, dy) = spec.distractor_region
            p = np.array([rng.uniform(*dx), rng.uniform(*dy)])
            radius = 0.035
            for box in (s, r):
                lo, hi = box.min(0), box.max(0)
                assert np.linalg.norm(p - np.clip(p, lo, hi)) > radius + 0.01, (task, p, lo, hi)


def test_success_when_the_can_is_in_the_bin_and_not_otherwise(plate_env):
    for seed in (0, 1, 2):
        plate_env.reset(seed=seed)
        steps = run_home(plate_env, 10)  # the untouched layout: never a success
        assert not any(s[4]["success"] or s[2] for s in steps)
        plate_env.reset(seed=seed)
        teleport_into_receptacle(plate_env)
        steps = run_home(plate_env, 5)
        assert steps[-1][4]["success"] and steps[-1][2] and not steps[-1][3]  # terminated on success
        assert len(steps) <= 3 and steps[-1][1] == 1.0
        assert plate_env.success_terms() == {"in_receptacle": True, "released": True}


def test_a_physics_blow_up_voids_the_episode(plate_env):
    """MuJoCo resets the whole simulation when the state blows up (mjWARN_BADQPOS/QVEL/QACC): the objects jump back
    to their model positions, which may even pass the success check. The env raises instead (the protocol records a failed
    episode with the error), and a plain episode never trips it."""
    from gala_exp.envs.gr1_tabletop import PhysicsUnstableError

    plate_env.reset(seed=0)
    run_home(plate_env, 3)  # healthy steps raise nothing
    data = plate_env.scene.sim.data._data
    data.qvel[:] = 1e12  # far beyond MuJoCo's mjMAXVAL: the next step resets the simulation
    with pytest.raises(PhysicsUnstableError, match="physics became unstable at step 4"):
        plate_env.step(plate_env.home)
    with pytest.raises(RuntimeError, match="call reset"):
        plate_env.step(plate_env.home)
    plate_env.reset(seed=0)
    assert not any(s[2] for s in run_home(plate_env, 3))  # usable again after a reset


def test_a_held_can_is_not_released(plate_env):
    plate_env.reset(seed=0)
    sc = plate_env.scene
    d = sc.sim.data._data
    grip = d.site_xpos[sc.sim.model.site_name2id("gripper0_right_grip_site")]
    rot = d.site_xmat[sc.sim.model.site_name2id("gripper0_right_grip_site")].reshape(3, 3)
    a, b = obj_free_qpos(plate_env)
    d.qpos[a:b] = np.concatenate([grip + rot @ (GRASP_OFFSET - [0, 0, 0.014]), [1, 0, 0, 0]])  # against the palm
    sc.sim.forward()
    assert sc.success_terms()["released"] is False


def assert_closing_is_graded(env, seed, qpos_addr, term, opened: dict, closed: dict):
    """A closing task's check: the can in the open container (``teleport_into_receptacle(**opened)``) is no success
    and only ``term`` fails; in the closed one (``**closed``) it is, within 3 steps; the container closed (its joint,
    ``qpos_addr``, set to the closed value) with the can still on the source is none."""
    env.reset(seed=seed)
    teleport_into_receptacle(env, **opened)
    steps = run_home(env, 5)
    assert not steps[-1][4]["success"] and len(steps) == 5
    assert env.success_terms() == {"in_receptacle": True, "released": True, term: False}
    env.reset(seed=seed)
    teleport_into_receptacle(env, **closed)
    steps = run_home(env, 5)
    assert steps[-1][4]["success"] and steps[-1][2] and len(steps) <= 3
    env.reset(seed=seed)
    env.scene.sim.data._data.qpos[qpos_addr] = next(iter(closed.values()))  # closed, the can still on its source
    env.scene.sim.forward()
    assert not any(s[4]["success"] for s in run_home(env, 5))


def test_lid_task_needs_the_lid_closed(lid_env):
    for seed in (0, 1):
        lid_env.reset(seed=seed)
        assert lid_env.scene.lid_angle() == pytest.approx(LID_OPEN_RAD, abs=0.06)
        assert_closing_is_graded(lid_env, seed, lid_env.scene.lid_qpos_addr, "lid_closed",
                                 opened={"lid": LID_OPEN_RAD}, closed={"lid": 0.0})


def test_drawer_task_needs_the_drawer_closed(drawer_env):
    """The drawer starts pulled out and stays there; the can in the open drawer is no success, in the pushed-in
    drawer it is; a pushed-in drawer with the can still on the board is not. The opening is read from MuJoCo's own
    joint by name."""
    sc = drawer_env.scene
    joint = sc.sim.model.joint_id2name(sc.sim.model._model.jnt_qposadr.tolist().index(sc.drawer_qpos_addr))
    d = sc.sim.data._data
    for seed in (0, 1):
        drawer_env.reset(seed=seed)
        assert float(d.joint(joint).qpos[0]) == sc.drawer_opening() == pytest.approx(DRAWER_OPEN_M, abs=0.005)
        run_home(drawer_env, 10)
        assert sc.drawer_opening() == pytest.approx(DRAWER_OPEN_M, abs=0.005)  # nothing pushes it
        assert_closing_is_graded(drawer_env, seed, sc.drawer_qpos_addr, "drawer_closed",
                                 opened={}, closed={"drawer": 0.0})
        drawer_env.reset(seed=seed)
        teleport_into_receptacle(drawer_env, drawer=0.0)
        run_home(drawer_env, 3)
        assert float(d.joint(joint).qpos[0]) < DRAWER_CLOSED_M  # the pushed-in drawer stays in, by MuJoCo's joint


def test_the_distractor_stands_on_the_table_and_is_not_graded():
    """The novel-object task moves the bottle; the can stands in its own region, upright on the table, and
    putting the can in the bin is no success. The other tasks' layouts do not draw a distractor."""
    from gala_exp.envs.gr1_tabletop import GR1TabletopEnv
    from gala_exp.envs.scene import TABLE_TOP_Z

    env = GR1TabletopEnv("gala_sim/PnPNovelBottleFromPlateToBin", render=False, max_steps=720)
    try:
        sc = env.scene
        spec = get_task(env.task)
        assert spec.obj == "bottle" and spec.distractor == "can"
        for seed in (0, 1, 2):
            env.reset(seed=seed)
            run_home(env, 5)
            d = sc.sim.data._data
            pos, zaxis = d.xpos[sc.distractor_body_id], d.xmat[sc.distractor_body_id].reshape(3, 3)[:, 2]
            (dx, dy) = spec.distractor_region
            assert dx[0] <= pos[0] <= dx[1] and dy[0] <= pos[1] <= dy[1] and zaxis[2] > 0.99
            assert 0.0 < pos[2] - TABLE_TOP_Z < 0.1  # resting on the table, not sunk in it or dropped onto it
            assert d.xmat[sc.obj_body_id].reshape(3, 3)[2, 2] > 0.99  # the bottle stands on the plate
            # the distractor in the bin: no success (only the bottle is graded)
            c, rot = sc.receptacle_frame()
            low, _ = sc.receptacle_interior()
            a, _ = sc.sim.model.get_joint_qpos_addr(sc.distractor.joints[0])
            d.qpos[a:a + 7] = np.concatenate([c + rot @ np.array([0.0, 0.0, low[2] + 0.045]), [1.0, 0, 0, 0]])
            sc.sim.forward()
            assert not any(s[4]["success"] for s in run_home(env, 5))
    finally:
        env.close()
    assert all(get_task(t).distractor is None for t in TASKS if t != "gala_sim/PnPNovelBottleFromPlateToBin")


def test_truncation_at_max_steps(plate_env):
    plate_env.max_steps = 40
    try:
        plate_env.reset(seed=1)
        steps = run_home(plate_env, 45)
        assert len(steps) == 40 and steps[-1][3] and not steps[-1][2]  # truncated at max_steps, not terminated
        assert not any(s[3] for s in steps[:-1])
        with pytest.raises(RuntimeError, match="call reset"):
            plate_env.step(plate_env.home)
        plate_env.reset(seed=1)
        plate_env.step(plate_env.home)
    finally:
        plate_env.max_steps = 720


def test_letterboxed_upright_ego_view_matches_mujoco_renderer(ego_env):
    assert letterbox_rows(256) == (43, 211) and letterbox_rows(128) == (22, 106) and letterbox_rows(64) == (11, 53)
    obs, _ = ego_env.reset(seed=2)
    frame = obs["video.ego_view"]
    top, end = letterbox_rows(64)
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    assert frame[:top].max() == 0 and frame[end:].max() == 0 and frame[top:end].mean() > 40
    # MuJoCo's own Renderer returns images upright: our band must be the same picture
    sc = ego_env.scene
    with mujoco.Renderer(sc.sim.model._model, end - top, 64) as r:  # the env's geom groups: visual, no collision
        r.update_scene(sc.sim.data._data, camera=EGO_CAMERA, scene_option=sc.sim._render_context_offscreen.vopt)
        ref = r.render()
    diff = np.abs(frame[top:end].astype(int) - ref.astype(int)).mean()
    flipped = np.abs(frame[top:end][::-1].astype(int) - ref.astype(int)).mean()
    assert diff < 3.0 < flipped
    np.testing.assert_array_equal(ego_env.render(), frame)


def test_replayed_sim_states_reproduce_the_frames(ego_env):
    rng = np.random.default_rng(0)
    obs, _ = ego_env.reset(seed=7)
    states, frames = [ego_env.get_sim_state()], [obs["video.ego_view"]]
    action = {k: np.array(v, float) for k, v in ego_env.home.items()}
    for _ in range(12):
        action["action.right_arm"] = action["action.right_arm"] + rng.normal(0, 0.05, 7)
        action["action.waist"] = action["action.waist"] + rng.normal(0, 0.02, 3)
        obs, *_ = ego_env.step(action)
        states.append(ego_env.get_sim_state())
        frames.append(obs["video.ego_view"])
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.5  # the arm moved in view
    ego_env.reset(seed=7)
    for k in (12, 5, 0):
        ego_env.set_sim_state(states[k])
        np.testing.assert_array_equal(ego_env.render_ego(), frames[k])
    with pytest.raises(ValueError, match="sim state"):
        ego_env.set_sim_state(states[0][:-1])


def test_gymnasium_env_checker(ego_env):
    from gymnasium.utils.env_checker import check_env

    check_env(ego_env, skip_render_check=False)


def test_sync_vector_env(plate_env, lid_env):
    """Two tasks side by side (the session envs, not closed here): batched states, per-env success flags."""
    venv = gym.vector.SyncVectorEnv([lambda: plate_env, lambda: lid_env])
    obs, info = venv.reset(seed=[0, 1])
    assert obs["state.right_arm"].shape == (2, 7) and len(obs["annotation.human.coarse_action"]) == 2
    act = {k: np.stack([v, v]) for k, v in plate_env.home.items()}
    for _ in range(3):
        obs, _, term, trunc, info = venv.step(act)
    assert term.shape == (2,) and not term.any() and not trunc.any() and info["success"].tolist() == [False, False]


def test_async_vector_env_and_a_picklable_factory():
    factory = SimEnvFactory(render=False, max_steps=4)
    assert pickle.loads(pickle.dumps(factory)).max_steps == 4
    fn = functools.partial(factory, "gala_sim/PnPCanFromCuttingboardToPan")
    venv = gym.vector.AsyncVectorEnv([fn, fn], shared_memory=False)
    try:
        obs, _ = venv.reset(seed=[5, 5])
        np.testing.assert_array_equal(obs["state.left_arm"][0], obs["state.left_arm"][1])  # same seed, same state
        home = venv.call("home")[0]
        act = {k: np.stack([v, v]) for k, v in home.items()}
        truncs = [venv.step(act)[3] for _ in range(4)]
        assert truncs[-1].all() and not truncs[0].any()  # truncated at max_steps=4 in both workers
    finally:
        venv.close()


@pytest.mark.slow
def test_contact_sheet_tiles_are_the_reset_views(tmp_path, ego_env):
    from PIL import Image

    from gala_exp.envs.gr1_tabletop import contact_sheet, main

    path = contact_sheet(tmp_path / "sheet.png", tasks=["gala_sim/PnPCanFromPlateToBin"], seeds=(0, 1), image_size=64)
    sheet = np.asarray(Image.open(path).convert("RGB"))
    assert sheet.shape == (4 + 64 + 14 + 4, 4 + 2 * (64 + 4), 3)  # one row of two labelled tiles
    for c, seed in enumerate((0, 1)):
        obs, _ = ego_env.reset(seed=seed)
        x = 4 + c * (64 + 4)
        np.testing.assert_array_equal(sheet[4 + 14:4 + 14 + 64, x:x + 64], obs["video.ego_view"])
    assert main(["contact-sheet", "--out", str(tmp_path / "cli.png"), "--tasks", "gala_sim/PnPCanFromPlateToBin",
                 "--seeds", "3", "--size", "32"]) == 0 and (tmp_path / "cli.png").stat().st_size > 500


def test_the_privileged_observation_is_the_simulators_object_positions():
    from gala_exp.envs.gr1_tabletop import GR1TabletopEnv

    env = GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", render=False, privileged=True)
    try:
        obs, _ = env.reset(seed=5)
        m, d = env.scene.sim.model._model, env.scene.sim.data._data
        can = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, env.scene.obj.root_body)]
        rec = d.xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, env.scene.receptacle.root_body)]
        np.testing.assert_array_equal(obs["state.environment"], np.concatenate([can, rec]))
        assert env.observation_space.contains(obs)
        obs2, *_ = env.step(env.home)
        assert obs2["state.environment"].shape == (6,)
        plain = GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", render=False)
        assert "state.environment" not in plain.reset(seed=5)[0]
        plain.close()
    finally:
        env.close()


@pytest.mark.parametrize("size", [128, 256])
def test_the_robocasa_camera_renders_robocasas_dataset_crop(size):
    """camera="robocasa": the ego band is RoboCasa's own pipeline — its 1280 x 800 `egoview` frame (on the head-pitch
    body, 77 degrees), cropped to rows 310..770 and columns 110..1130 and resized (cv2, INTER_AREA) into the band —
    rendered directly at the band's size; the camera sits where RoboCasa mounts it (the body's pose composed with
    RoboCasa's pos and quat); the view is not robosuite's head camera's."""
    import cv2

    import torch

    from gala_exp.contracts.gr00t import VIDEO_KEY
    from gala_exp.envs.gr1_tabletop import GR1TabletopEnv
    from gala_exp.geometry.rotations import quaternion_to_matrix  # normalises, as MuJoCo's compiler does
    from gala_exp.envs.scene import ROBOCASA_CAMERA, ROBOCASA_CROP_CAMERA, ROBOCASA_EGO, ROBOCASA_EGO_CROP

    env = GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", image_size=size, camera="robocasa")
    plain = GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", image_size=size)
    try:
        got = env.reset(seed=0)[0][VIDEO_KEY]
        other = plain.reset(seed=0)[0][VIDEO_KEY]
        top, end = env.rows
        sim = env.scene.sim
        sim._render_context_offscreen.gl_ctx.make_current()
        full = sim.render(camera_name=ROBOCASA_CAMERA, width=1280, height=800)[::-1]
        r0, r1, c0, c1 = ROBOCASA_EGO_CROP
        want = cv2.resize(full[r0:r1, c0:c1], (size, end - top), interpolation=cv2.INTER_AREA)
        diff = np.abs(got[top:end].astype(int) - want.astype(int)).mean()
        assert diff < 4.0, diff  # anti-aliasing apart (INTER_AREA averages, the direct render samples)
        assert not got[:top].any() and not got[end:].any()
        assert np.abs(got.astype(int) - other.astype(int)).mean() > 10  # another camera, another view
        m, d = sim.model._model, sim.data._data
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOCASA_EGO["body"])
        R = d.xmat[body].reshape(3, 3)
        for name in (ROBOCASA_CAMERA, ROBOCASA_CROP_CAMERA):
            cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
            np.testing.assert_allclose(d.cam_xpos[cam], d.xpos[body] + R @ np.array(ROBOCASA_EGO["pos"]), atol=1e-9)
            np.testing.assert_allclose(d.cam_xmat[cam].reshape(3, 3), R @ quaternion_to_matrix(torch.tensor(ROBOCASA_EGO["quat"], dtype=torch.float64)).numpy(),
                                       atol=1e-6)
        assert m.cam_fovy[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, ROBOCASA_CAMERA)] == pytest.approx(77.0)
    finally:
        env.close()
        plain.close()
    with pytest.raises(ValueError, match="camera must be one of"):
        GR1TabletopEnv("gala_sim/PnPCanFromPlateToBin", camera="wrist")
