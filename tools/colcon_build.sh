#!/usr/bin/env bash
# Build the workspace with colcon, as a ROS lab would, but against the project environment
# (the ROS 2 wheels in .venv stand in for /opt/ros/jazzy).
# Usage: colcon_build.sh OUT_DIR [--python-only]
#   --python-only  build the ament_python packages only, against the rehab_interfaces that
#                  setup_env.sh installed into the environment (an underlay, as a lab's
#                  workspace that already holds the interfaces); seconds instead of minutes.
# Leaves OUT_DIR/build, OUT_DIR/install and OUT_DIR/log.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${REHAB_VENV:-$ROOT/.venv}"
OUT="${1:?usage: colcon_build.sh OUT_DIR [--python-only]}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
cd "$ROOT"
BASES=(src)
if [ "${2:-}" = "--python-only" ]; then
  BASES=()
  for pkg in src/*/; do
    grep -q '<build_type>ament_python</build_type>' "$pkg/package.xml" 2>/dev/null \
      && BASES+=("${pkg%/}")
  done
elif [ -n "${2:-}" ]; then
  echo "colcon_build.sh: unknown option '$2' (valid: --python-only)" >&2
  exit 2
fi
"$VENV/bin/colcon" --log-base "$OUT/log" build \
  --base-paths "${BASES[@]}" \
  --build-base "$OUT/build" --install-base "$OUT/install" \
  --event-handlers console_direct- \
  --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
