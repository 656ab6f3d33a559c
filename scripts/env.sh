# Sourced by scripts/main.sh and scripts/test.sh: make (once) and activate the project's virtual environment.
# - Creates .venv (or $GALA_VENV) with torch first, then the package and its pinned ranges (pyproject.toml).
#   GALA_TORCH picks the torch requirement: the default is the CPU build 2.13.0; a GPU user installs a CUDA
#   build instead (e.g. GALA_TORCH="torch==2.13.0 --index-url <your CUDA wheel index>"), or pre-installs torch
#   into the venv, which is then kept.
# - Re-installs only when pyproject.toml changed (a stamp file in the venv).
# - Installs the system libraries MuJoCo's offscreen rendering needs (EGL, OSMesa) when they are missing.
# - Creates .venv-hands (or $GALA_HANDS_VENV): mediapipe's hand landmarker, which cannot share .venv
#   (requirements-hands.txt; gala_exp.hands.landmarks calls it); GALA_HANDS=0 skips it.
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

_gala_hands_venv() {
  # the hand-landmark environment (requirements-hands.txt: mediapipe cannot share .venv); GALA_HANDS=0 skips it
  [ "${GALA_HANDS:-1}" = "0" ] && return 0
  local hv="${GALA_HANDS_VENV:-$GALA_ROOT/.venv-hands}" stamp want
  stamp="$hv/.gala-stamp"
  want="$(sha256sum "$GALA_ROOT/requirements-hands.txt" | cut -d' ' -f1)"
  if [ -x "$hv/bin/python" ] && [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
    return 0
  fi
  echo "[gala-exp] setting up $hv (mediapipe's hand landmarker, once)"
  [ -x "$hv/bin/python" ] || "$PY" -m venv "$hv"
  "$hv/bin/pip" install -q --no-deps -r "$GALA_ROOT/requirements-hands.txt"
  "$hv/bin/python" -c "import mediapipe.python.solutions.hands" >/dev/null
  echo "$want" > "$stamp"
}

_gala_syslibs
_gala_venv
_gala_hands_venv
export PATH="$VENV/bin:$PATH"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
export PYOPENGL_PLATFORM="${PYOPENGL_PLATFORM:-$MUJOCO_GL}"
