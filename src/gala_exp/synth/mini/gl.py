"""The offscreen OpenGL backend MuJoCo renders the mini corpus with (EGL or OSMesa), probed once per build."""

from __future__ import annotations

import os
import subprocess
import sys

__all__ = ["select_gl_backend"]


def select_gl_backend() -> str:
    """The offscreen GL backend the workers use: $MUJOCO_GL if set, else the first of EGL, OSMesa that can create
    a MuJoCo renderer here (probed in a subprocess, since MuJoCo fixes the backend at import). Sets MUJOCO_GL and
    PYOPENGL_PLATFORM in this process's environment (inherited by workers)."""
    if os.environ.get("MUJOCO_GL"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
        return os.environ["MUJOCO_GL"]
    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); r = mujoco.Renderer(m, 8, 8); r.update_scene(mujoco.MjData(m)); r.render();"
             " r.close()")
    errors = {}
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        try:
            res = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.SubprocessError) as e:
            errors[backend] = str(e)
            continue
        if res.returncode == 0:
            os.environ["MUJOCO_GL"] = os.environ["PYOPENGL_PLATFORM"] = backend
            return backend
        errors[backend] = res.stderr.strip().splitlines()[-1:] or res.returncode
    raise RuntimeError(f"no offscreen OpenGL backend works for MuJoCo here (tried: {errors}); install EGL or OSMesa "
                       "(Debian: apt-get install -y libegl1 libosmesa6) or set MUJOCO_GL")
