#!/usr/bin/env bash
# Set up .venv from nothing (idempotent): ROS 2 Kilted wheels, numerics, the
# ros2_tire_ride_msgs interface package (built with cmake into the venv) and
# this package (editable).  Re-running is cheap: each step is skipped when its
# stamp is newer than its inputs.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
py="${PYTHON:-python3}"
cd "$root"

stamp_ok() {  # stamp_ok STAMP INPUT...: true when STAMP exists and is newer than all inputs
  local s="$1"; shift
  [ -f "$s" ] || return 1
  for f in "$@"; do [ "$f" -nt "$s" ] && return 1; done
  return 0
}

if [ ! -x "$venv/bin/python" ]; then
  echo "[setup] creating $venv"
  "$py" -m venv "$venv"
  "$venv/bin/pip" install -q --upgrade pip >/dev/null 2>&1
fi
pip_install() {  # pip install, without the noise of this machine's unused local index entries
  "$venv/bin/pip" install -q --disable-pip-version-check "$@" 2>&1 | { grep -v "is neither a file nor a directory" || true; }
  return "${PIPESTATUS[0]}"
}

if ! stamp_ok "$venv/.stamp-wheels" requirements.txt requirements-build.txt; then
  echo "[setup] installing pinned wheels"
  pip_install -r requirements.txt -r requirements-build.txt
  rm -f "$venv/.stamp-msgs"          # re-installed wheels bring unpatched cmake files back
  touch "$venv/.stamp-wheels"
fi

msg_inputs=(msg_defs/package.xml msg_defs/CMakeLists.txt msg_defs/msg/*.msg)
if ! stamp_ok "$venv/.stamp-msgs" "${msg_inputs[@]}"; then
  echo "[setup] building ros2_tire_ride_msgs"
  # The wheels' exported CMake targets hard-code the manylinux builder's include
  # dirs; point them at this venv's Python and numpy headers (idempotent).
  pyinc=$("$venv/bin/python" -c 'import sysconfig;print(sysconfig.get_paths()["include"])')
  npinc=$("$venv/bin/python" -c 'import numpy;print(numpy.get_include())')
  { grep -rlE '/opt/python/cp311-cp311' "$venv/share" --include='*.cmake' 2>/dev/null || true; } | xargs -r sed -i \
    -e "s#/opt/python/cp311-cp311/include/python3.11#$pyinc#g" \
    -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$npinc#g"
  build="$root/build/msg_defs"
  rm -rf "$build"; mkdir -p "$build"
  AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" cmake -S msg_defs -B "$build" \
    -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$venv/bin/python" \
    -DBUILD_TESTING=OFF >"$root/build/msg_defs.cmake.log" 2>&1 \
    || { cat "$root/build/msg_defs.cmake.log"; exit 1; }
  AMENT_PREFIX_PATH="$venv" cmake --build "$build" -j2 >>"$root/build/msg_defs.cmake.log" 2>&1 \
    || { tail -50 "$root/build/msg_defs.cmake.log"; exit 1; }
  cmake --install "$build" >>"$root/build/msg_defs.cmake.log" 2>&1 \
    || { tail -50 "$root/build/msg_defs.cmake.log"; exit 1; }
  touch "$venv/.stamp-msgs"
fi

if ! stamp_ok "$venv/.stamp-pkg" setup.py setup.cfg package.xml; then
  echo "[setup] installing ros2_tire_ride (editable)"
  pip_install --no-deps --no-build-isolation -e .
  touch "$venv/.stamp-pkg"
fi
