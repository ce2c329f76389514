#!/usr/bin/env bash
# Build the workspace with colcon, as a ROS lab would, but against the project environment
# (the ROS 2 wheels in .venv stand in for /opt/ros/jazzy). Usage: colcon_build.sh OUT_DIR
# Leaves OUT_DIR/build, OUT_DIR/install and OUT_DIR/log.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${REHAB_VENV:-$ROOT/.venv}"
OUT="${1:?usage: colcon_build.sh OUT_DIR}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
cd "$ROOT"
"$VENV/bin/colcon" --log-base "$OUT/log" build \
  --base-paths src \
  --build-base "$OUT/build" --install-base "$OUT/install" \
  --event-handlers console_direct- \
  --cmake-args -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF
