# Sourced by scripts/main.sh and scripts/test.sh: make (once) and activate the project's virtual environment.
# - Creates .venv (or $GALA_VENV) with torch first, then the package and its pinned ranges (pyproject.toml).
#   GALA_TORCH picks the torch requirement: the default is the CPU build 2.13.0; a GPU user installs a CUDA
#   build instead (e.g. GALA_TORCH="torch==2.13.0 --index-url <your CUDA wheel index>"), or pre-installs torch
#   into the venv, which is then kept.
# - Re-installs only when pyproject.toml changed (a stamp file in the venv).
# - Installs the system libraries MuJoCo's offscreen rendering needs (EGL, OSMesa) when they are missing.
set -euo pipefail
GALA_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export GALA_ROOT
VENV="${GALA_VENV:-$GALA_ROOT/.venv}"
PY="${PYTHON:-python3}"

_gala_syslibs() {
  if ldconfig -p 2>/dev/null | grep -q 'libEGL.so.1' && ldconfig -p 2>/dev/null | grep -q 'libOSMesa.so'; then
    return 0
  fi
  if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "[gala-exp] installing offscreen rendering libraries (libegl1, libgl1, libosmesa6)"
    apt-get update -qq >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libegl1 libgl1 libosmesa6 >/dev/null
  else
    echo "[gala-exp] warning: libEGL/libOSMesa not found and cannot apt-get; MuJoCo rendering may fail" >&2
  fi
}

_gala_venv() {
  local stamp="$VENV/.gala-stamp" want
  want="$(sha256sum "$GALA_ROOT/pyproject.toml" | cut -d' ' -f1)"
  if [ -x "$VENV/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    return 0
  fi
  echo "[gala-exp] setting up $VENV (a few minutes, once)"
  [ -x "$VENV/bin/python" ] || "$PY" -m venv "$VENV"
  if ! "$VENV/bin/python" -c "import torch" >/dev/null 2>&1; then
    # shellcheck disable=SC2086
    "$VENV/bin/pip" install -q ${GALA_TORCH:-torch==2.13.0}
  fi
  "$VENV/bin/pip" install -q -e "$GALA_ROOT[dev]"
  echo "$want" > "$stamp"
}

_gala_syslibs
_gala_venv
export PATH="$VENV/bin:$PATH"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-$MUJOCO_GL}"
