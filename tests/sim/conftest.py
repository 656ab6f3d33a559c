"""Session-scoped embedded-suite envs: a robosuite GR-1 build costs 5-25 s, so each is built once per session and
shared by the sim test files (tests reset them with their own seeds). Skipped cleanly without robosuite."""

from __future__ import annotations

import pytest


def _make(task: str, **kw):
    pytest.importorskip("robosuite")
    from gala_exp.envs.gr1_tabletop import GR1TabletopEnv

    return GR1TabletopEnv(task, **kw)


@pytest.fixture(scope="session")
def plate_env():
    """PnPCanFromPlateToBin, render=False (the fast path)."""
    env = _make("gala_sim/PnPCanFromPlateToBin", render=False, max_steps=720)
    yield env
    env.close()


@pytest.fixture(scope="session")
def lid_env():
    """PnPCanToBoxClose, render=False."""
    env = _make("gala_sim/PnPCanToBoxClose", render=False, max_steps=720)
    yield env
    env.close()


@pytest.fixture(scope="session")
def drawer_env():
    """PnPCanToDrawerClose, render=False."""
    env = _make("gala_sim/PnPCanToDrawerClose", render=False, max_steps=720)
    yield env
    env.close()


@pytest.fixture(scope="session")
def ego_env():
    """PnPCanFromPlateToBin with the ego camera at 64 x 64."""
    env = _make("gala_sim/PnPCanFromPlateToBin", render=True, image_size=64, max_steps=720)
    yield env
    env.close()


@pytest.fixture(scope="session")
def plate_demos(tmp_path_factory):
    """Two real scripted demonstrations of PnPCanFromPlateToBin written by ``make_demos`` (LeRobot v2.0, the
    RoboCasa-GR1 layout, 128-px ego view; demonstration seed 0): ``root/PnPCanFromPlateToBin`` and its
    ``root/.progress`` attempts."""
    pytest.importorskip("robosuite")
    from gala_exp.envs.experts import ScriptedExpert
    from gala_exp.envs.gr1_tabletop import SimEnvFactory
    from gala_exp.synth.sim_demos import make_demos

    root = tmp_path_factory.mktemp("plate_demos")
    make_demos(["gala_sim/PnPCanFromPlateToBin"], root, env_factory=SimEnvFactory(render=False),
               render_factory=SimEnvFactory(), expert=ScriptedExpert(), episodes_per_task=2, seed=0, workers=0,
               progress=False)
    return root
