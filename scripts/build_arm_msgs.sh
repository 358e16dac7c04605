#!/usr/bin/env bash
# Build the arm_msgs interface package and install it into a Python venv that
# holds ROS 2 from the PyPI wheels (ros-rclpy, ros-std-msgs, ...).
#
# Usage: scripts/build_arm_msgs.sh [VENV]     (default: <repo>/.venv)
#
# The package is installed into the venv prefix itself, which is an ament
# prefix, so `from arm_msgs.msg import ControllerState` then works in the venv
# with no PYTHONPATH / LD_LIBRARY_PATH.
#
# Idempotent: a stamp file in the venv records a hash of the arm_msgs/ sources
# (and of this script); when it matches and the install is present, nothing is
# done. Silent on success; the build log is build/arm_msgs.log, and its tail is
# printed on failure (exit status non-zero).
set -euo pipefail

REPO_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV_ARG="${1:-.venv}"
case "$VENV_ARG" in
  /*) VENV="$VENV_ARG" ;;
  *) VENV="$REPO_ROOT/$VENV_ARG" ;;
esac
if [ ! -x "$VENV/bin/python" ]; then
  echo "build_arm_msgs.sh: no Python venv at $VENV" >&2
  exit 2
fi
VENV="$(cd "$VENV" && pwd)"

SRC="$REPO_ROOT/arm_msgs"
BUILD_ROOT="$REPO_ROOT/build"
BUILD="$BUILD_ROOT/arm_msgs"
LOG="$BUILD_ROOT/arm_msgs.log"
STAMP="$VENV/share/arm_msgs/.arm_msgs_build_stamp"

# Hash of what the install depends on: the package sources, this script, and the
# versions (package.xml) of the ROS packages it is generated and built against.
sources_hash() {
  (
    cd "$REPO_ROOT"
    find arm_msgs -type f -print0 | LC_ALL=C sort -z | xargs -0 sha256sum
    sha256sum scripts/build_arm_msgs.sh
    for dep in std_msgs rosidl_default_generators rosidl_generator_py rclpy; do
      cat "$VENV/share/$dep/package.xml" 2>/dev/null || echo "missing $dep"
    done
  ) | sha256sum | cut -d' ' -f1
}

# Installed and up to date? (A stamp alone is not enough: check the products.)
is_up_to_date() {
  [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$HASH" ] || return 1
  [ -f "$VENV/lib/libarm_msgs__rosidl_typesupport_c.so" ] || return 1
  compgen -G "$VENV/lib/python3*/site-packages/arm_msgs/msg/_controller_state.py" >/dev/null
}

HASH="$(sources_hash)"
if is_up_to_date; then
  exit 0
fi

if [ ! -d "$BUILD_ROOT" ]; then
  mkdir -p "$BUILD_ROOT"
fi
# colcon must not crawl into build folders.
[ -e "$BUILD_ROOT/COLCON_IGNORE" ] || : > "$BUILD_ROOT/COLCON_IGNORE"

# One build at a time (e.g. concurrent test sessions); re-check after the wait.
exec 9> "$BUILD_ROOT/arm_msgs.lock"
flock 9
HASH="$(sources_hash)"
if is_up_to_date; then
  exit 0
fi

# A build tree configured for another venv would install there: start afresh.
if [ -f "$BUILD/CMakeCache.txt" ] &&
   ! grep -qxF "CMAKE_INSTALL_PREFIX:PATH=$VENV" "$BUILD/CMakeCache.txt"; then
  rm -rf "$BUILD"
fi

# What sourcing an ament prefix would set; the generators need AMENT_PREFIX_PATH
# (without it: "No 'rosidl_typesupport_c' found").
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export PATH="$VENV/bin:$PATH"

fail() {
  echo "build_arm_msgs.sh: $1 failed; last lines of $LOG:" >&2
  tail -n 40 "$LOG" >&2
  exit 1
}

start=$SECONDS
{
  echo "== arm_msgs build $(date -u +%Y-%m-%dT%H:%M:%SZ) into $VENV (hash $HASH)"
} > "$LOG"

cmake -S "$SRC" -B "$BUILD" \
  -DCMAKE_INSTALL_PREFIX="$VENV" \
  -DCMAKE_PREFIX_PATH="$VENV" \
  -DCMAKE_BUILD_TYPE=Release \
  -DBUILD_TESTING=OFF \
  -DPython3_EXECUTABLE="$VENV/bin/python" \
  >> "$LOG" 2>&1 || fail "cmake configure"
cmake --build "$BUILD" -j2 >> "$LOG" 2>&1 || fail "cmake --build"
cmake --install "$BUILD" >> "$LOG" 2>&1 || fail "cmake --install"

# Check the install from the venv's own interpreter, with a clean environment
# for the variables that would hide a broken install.
env -u PYTHONPATH -u LD_LIBRARY_PATH -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
  "$VENV/bin/python" -c "from arm_msgs.msg import ControllerState; ControllerState()" \
  >> "$LOG" 2>&1 || fail "import check"

echo "$HASH" > "$STAMP"
echo "== done in $((SECONDS - start)) s" >> "$LOG"
