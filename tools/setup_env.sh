#!/usr/bin/env bash
# Create (or bring up to date) the project's environment without a system ROS:
#   .venv/            pinned ROS 2 Jazzy wheels, MuJoCo, numpy, mcap, rosbags, tools
#   build/interfaces  CMake build of rehab_interfaces, installed into .venv
#   the ament_python packages installed editable (console scripts on PATH)
# Idempotent: each step is keyed by a hash of its inputs and skipped when nothing changed.
# Any failure exits non-zero with the step named, and the step's stamp is not written, so a
# half-built environment never looks done.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${REHAB_VENV:-$ROOT/.venv}"
LOCK="$ROOT/tools/requirements.lock"
STAMPS="$VENV/.rehab-stamps"
PY_PACKAGES=(rehab_sim rehab_control rehab_metrics rehab_bringup rehab_ui)
PY_PACKAGES+=(rehab_records)   # records store, progress, FHIR/CSV export (docs/records.md)
PY_PACKAGES+=(rehab_study)     # virtual clinical studies on Dask (docs/study.md)

say() { printf '[setup] %s\n' "$*"; }
die() { printf '[setup] ERROR: %s\n' "$*" >&2; exit 1; }

hash_of() { cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1; }
stamp_ok() { [ -f "$STAMPS/$1" ] && [ "$(cat "$STAMPS/$1")" = "$2" ]; }
stamp_set() { mkdir -p "$STAMPS"; printf '%s' "$2" > "$STAMPS/$1"; }

# --- 0. tools the build needs -------------------------------------------------------------
PYTHON="${PYTHON:-python3}"
command -v "$PYTHON" >/dev/null || die "python3 not found; install CPython 3.10-3.13."
"$PYTHON" - <<'EOF' || die "CPython 3.10-3.13 is required (ROS 2 Jazzy wheels exist only for those)."
import sys
sys.exit(0 if (3, 10) <= sys.version_info[:2] <= (3, 13) else 1)
EOF
for tool in cmake make cc c++; do
  command -v "$tool" >/dev/null || die "'$tool' not found; it is needed to build rehab_interfaces (Debian: apt-get install cmake build-essential)."
done

# --- 0b. PostgreSQL server binaries (rehab_records) ---------------------------------------
# tests/records starts a throw-away cluster of its own with initdb; only the binaries are
# needed. Installed with apt-get only when missing; a cluster Debian starts is stopped again.
pg_initdb() { ls /usr/lib/postgresql/*/bin/initdb 2>/dev/null | sort -V | tail -n 1; }
if [ -z "$(pg_initdb)" ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    say "installing PostgreSQL server binaries (Debian package postgresql) for tests/records"
    export DEBIAN_FRONTEND=noninteractive
    { apt-get update -q && apt-get install -y -q --no-install-recommends postgresql; } \
      > /tmp/rehab-setup-postgresql.log 2>&1 \
      || die "apt-get could not install postgresql; see /tmp/rehab-setup-postgresql.log"
    for c in /etc/postgresql/*/main; do
      [ -d "$c" ] && pg_ctlcluster "$(basename "$(dirname "$c")")" main stop 2>/dev/null || true
    done
  else
    say "WARNING: no PostgreSQL server binaries; tests/records needs them (Debian: apt-get install postgresql)"
  fi
fi

# --- 1. virtual environment with pinned wheels --------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  say "creating virtual environment $VENV"
  "$PYTHON" -m venv "$VENV" || die "could not create the virtual environment at $VENV"
fi
req_hash="$(hash_of "$LOCK")"
if ! stamp_ok requirements "$req_hash"; then
  say "installing pinned packages (tools/requirements.lock)"
  "$VENV/bin/python" -m pip install --disable-pip-version-check -q --upgrade pip setuptools wheel \
    || die "pip could not upgrade itself (network or registry unreachable?)"
  "$VENV/bin/python" -m pip install --disable-pip-version-check -q -r "$LOCK" \
    || die "pip could not install tools/requirements.lock (see the pip error above)"
  rm -f "$STAMPS/cmake-paths" "$STAMPS/interfaces"
  stamp_set requirements "$req_hash"
fi

# --- 2. rewrite the wheel builder's absolute paths in the exported CMake files ------------
if ! stamp_ok cmake-paths "$req_hash"; then
  say "rewriting wheel-builder paths in exported CMake files"
  "$VENV/bin/python" "$ROOT/tools/fix_cmake_paths.py" "$VENV" || die "could not rewrite CMake paths"
  stamp_set cmake-paths "$req_hash"
fi

# --- 3. build and install rehab_interfaces -------------------------------------------------
IFACE="$ROOT/src/rehab_interfaces"
iface_hash="$(cd "$IFACE" && hash_of CMakeLists.txt package.xml msg/*.msg srv/*.srv)-$req_hash"
if ! stamp_ok interfaces "$iface_hash"; then
  say "building rehab_interfaces (rosidl)"
  BUILD="$ROOT/build/interfaces"
  rm -rf "$BUILD"
  mkdir -p "$BUILD"
  export CMAKE_PREFIX_PATH="$VENV" AMENT_PREFIX_PATH="$VENV"
  log="$BUILD/build.log"
  if ! ( cd "$BUILD" \
      && cmake "$IFACE" -DCMAKE_INSTALL_PREFIX="$VENV" -DPython3_EXECUTABLE="$VENV/bin/python" \
           -DBUILD_TESTING=OFF \
      && make -j2 \
      && make install ) > "$log" 2>&1; then
    tail -n 40 "$log" >&2
    die "building rehab_interfaces failed; full log: $log"
  fi
  stamp_set interfaces "$iface_hash"
fi

# --- 4. the ament_python packages, editable ------------------------------------------------
py_hash="$(cd "$ROOT/src" && hash_of $(for p in "${PY_PACKAGES[@]}"; do echo "$p/setup.py" "$p/setup.cfg" "$p/package.xml"; done))-$req_hash"
if ! stamp_ok python-packages "$py_hash"; then
  say "installing ${PY_PACKAGES[*]} (editable)"
  args=()
  for p in "${PY_PACKAGES[@]}"; do args+=(-e "$ROOT/src/$p"); done
  "$VENV/bin/python" -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation "${args[@]}" \
    || die "pip could not install the project's packages"
  stamp_set python-packages "$py_hash"
fi

# --- 4b. Chromium and ChromeDriver for the browser tests of rehab_ui (tests/ui) ----------
# Debian's packages, never a browser a test tool downloads. Skipped when /usr/bin/chromium
# exists; REHAB_SKIP_BROWSER=1 skips it on machines without root (the browser tests then
# skip, saying so; without that variable a missing browser fails them).
if [ -x /usr/bin/chromium ] && [ -x /usr/bin/chromedriver ]; then
  :
elif [ "${REHAB_SKIP_BROWSER:-0}" = "1" ]; then
  say "REHAB_SKIP_BROWSER=1: not installing chromium (the browser tests will skip)"
else
  command -v apt-get >/dev/null || die "/usr/bin/chromium is missing and apt-get is not available; install Debian's chromium and chromium-driver, or set REHAB_SKIP_BROWSER=1"
  SUDO=""
  if [ "$(id -u)" != "0" ]; then
    command -v sudo >/dev/null || die "installing chromium needs root (or set REHAB_SKIP_BROWSER=1)"
    SUDO="sudo -n"
  fi
  say "installing chromium and chromium-driver (Debian packages) for the browser tests"
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get update -q >/dev/null \
    || die "apt-get update failed (set REHAB_SKIP_BROWSER=1 to skip the browser)"
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends chromium chromium-driver >/dev/null \
    || die "apt-get could not install chromium chromium-driver (set REHAB_SKIP_BROWSER=1 to skip the browser)"
  [ -x /usr/bin/chromium ] || die "chromium installed but /usr/bin/chromium is missing"
fi

# --- 5. smoke check: the custom messages import and ROS initialises ------------------------
"$VENV/bin/python" - <<'EOF' || die "the environment is incomplete: rehab_interfaces or rclpy does not import"
import rclpy  # noqa: F401
from rehab_interfaces.msg import RobotState  # noqa: F401
EOF
say "environment ready: $VENV"
