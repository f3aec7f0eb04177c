# shellcheck shell=bash
# Prepares the workspace and its environment; sourced by scripts/test, scripts/demo and
# scripts/bench. Idempotent: each step runs only when its inputs changed.
#
#   1. .venv (Python 3.11) with the pinned dependencies of requirements/ (ROS 2 Jazzy from
#      wheels, or the ROS install under /opt/ros/jazzy when there is one);
#   2. `ros2` stand-in (scripts/lib/ros2_standin.py) in the venv when no real ros2 exists;
#   3. colcon build of src/ into install/;
#   4. the environment of install/ sourced into the calling shell.

SWARM_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
SWARM_VENV="$SWARM_ROOT/.venv"
SWARM_ROS_DISTRO_DIR=${SWARM_ROS_DISTRO_DIR:-/opt/ros/jazzy}

swarm_die() {
  echo "error: $*" >&2
  exit 1
}

swarm_log() {
  echo "[swarm] $*" >&2
}

swarm_find_python() {
  local candidate
  for candidate in "${PYTHON:-}" python3.11 python3; do
    [ -n "$candidate" ] || continue
    command -v "$candidate" >/dev/null 2>&1 || continue
    if "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
      command -v "$candidate"
      return 0
    fi
  done
  return 1
}

swarm_hash() {
  cat "$@" 2>/dev/null | sha256sum | cut -d' ' -f1
}

swarm_setup_venv() {
  local python use_ros_install=0 stamp want
  [ -f "$SWARM_ROS_DISTRO_DIR/setup.bash" ] && use_ros_install=1

  if [ -d "$SWARM_VENV" ] && ! "$SWARM_VENV/bin/python" -c 'import sys' >/dev/null 2>&1; then
    swarm_die "the virtual environment $SWARM_VENV is broken (its python does not run);" \
      "remove it with 'rm -rf $SWARM_VENV' and rerun"
  fi
  if [ ! -d "$SWARM_VENV" ]; then
    python=$(swarm_find_python) ||
      swarm_die "Python 3.11 not found; install python3.11 (or set PYTHON=/path/to/python3.11)"
    swarm_log "creating $SWARM_VENV with $python"
    if [ "$use_ros_install" = 1 ]; then
      # rclpy and the message packages come from the ROS install, seen through system packages.
      "$python" -m venv --system-site-packages "$SWARM_VENV" ||
        swarm_die "could not create $SWARM_VENV; check that python3.11-venv is installed"
    else
      "$python" -m venv "$SWARM_VENV" ||
        swarm_die "could not create $SWARM_VENV; check that python3.11-venv is installed"
    fi
  fi

  local reqs=("$SWARM_ROOT/requirements/python.txt")
  [ "$use_ros_install" = 1 ] || reqs+=("$SWARM_ROOT/requirements/ros-wheels.txt")
  want=$(swarm_hash "${reqs[@]}" "$SWARM_ROOT/requirements/constraints.txt")
  stamp="$SWARM_VENV/.swarm-requirements"
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    swarm_log "installing pinned dependencies into $SWARM_VENV (once; takes about a minute)"
    local args=() req
    for req in "${reqs[@]}"; do args+=(-r "$req"); done
    if ! "$SWARM_VENV/bin/pip" install --quiet --disable-pip-version-check \
      -c "$SWARM_ROOT/requirements/constraints.txt" "${args[@]}" >"$SWARM_VENV/.pip.log" 2>&1; then
      tail -n 20 "$SWARM_VENV/.pip.log" >&2
      swarm_die "pip install failed (log: $SWARM_VENV/.pip.log); check the package registry" \
        "is reachable and rerun"
    fi
    echo "$want" >"$stamp"
  fi
}

swarm_activate() {
  # shellcheck disable=SC1091
  . "$SWARM_VENV/bin/activate"
  if [ -f "$SWARM_ROS_DISTRO_DIR/setup.bash" ]; then
    set +u
    # shellcheck disable=SC1091
    . "$SWARM_ROS_DISTRO_DIR/setup.bash"
    set -u 2>/dev/null || true
    SWARM_UNDERLAY="$SWARM_ROS_DISTRO_DIR"
  else
    # The wheels lay out ROS's prefix (share/, lib/) inside the venv: it is the underlay.
    export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    SWARM_UNDERLAY="$VIRTUAL_ENV (ROS 2 Jazzy wheels)"
  fi
  export SWARM_UNDERLAY
}

swarm_install_ros2_standin() {
  local target="$SWARM_VENV/bin/ros2" source="$SWARM_ROOT/scripts/lib/ros2_standin.py"
  # A real ros2 (from a ROS install) wins; the stand-in is only ours to manage.
  if [ ! -e "$target" ] && command -v ros2 >/dev/null 2>&1; then
    return 0
  fi
  if [ ! -e "$target" ] || ! cmp -s <(tail -n +2 "$source") <(tail -n +2 "$target"); then
    { echo "#!$SWARM_VENV/bin/python"; tail -n +2 "$source"; } >"$target"
    chmod +x "$target"
  fi
}

swarm_build() {
  command -v cmake >/dev/null 2>&1 ||
    swarm_die "cmake not found; install it (for example 'apt-get install cmake') and rerun"
  command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 ||
    swarm_die "no C++ compiler found; install one (for example 'apt-get install g++') and rerun"
  local stamp="$SWARM_ROOT/install/.swarm-build" want
  # Hidden files and caches (.hypothesis/, __pycache__/) that test runs write are not inputs.
  want=$(cd "$SWARM_ROOT" && find src colcon.meta -type f -not -path '*/.*' \
    -not -path '*/__pycache__/*' -printf '%p %T@ %s\n' | sort | sha256sum | cut -d' ' -f1)
  if [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
    return 0
  fi
  swarm_log "colcon build (underlay: $SWARM_UNDERLAY)"
  mkdir -p "$SWARM_ROOT/log"
  if ! (cd "$SWARM_ROOT" && colcon build --metas colcon.meta \
    --event-handlers console_stderr- desktop_notification- status- \
    >"$SWARM_ROOT/log/swarm-build.log" 2>&1); then
    tail -n 30 "$SWARM_ROOT/log/swarm-build.log" >&2
    swarm_die "colcon build failed (log: log/swarm-build.log); fix the error above and rerun"
  fi
  # Byte-compile what colcon installed: with PYTHONDONTWRITEBYTECODE set (as on CI), every node
  # process would otherwise compile the stack's modules again at each start (~50 ms each, times
  # 3N + 2 processes).
  "$SWARM_VENV/bin/python" -m compileall -q "$SWARM_ROOT/install" >/dev/null ||
    swarm_die "byte-compiling install/ failed; rerun, or delete install/ and rerun"
  echo "$want" >"$stamp"
}

swarm_source_install() {
  set +u
  # shellcheck disable=SC1091
  . "$SWARM_ROOT/install/setup.bash"
  set -u 2>/dev/null || true
}

swarm_prepare() {
  swarm_setup_venv
  swarm_activate
  swarm_install_ros2_standin
  swarm_build
  swarm_source_install
  # Keep every run on this machine's loopback unless the user opened it on purpose.
  export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
  export PYTHONUNBUFFERED=1
}

# Picks a ROS_DOMAIN_ID no other run of this stack on the machine holds, and holds it (an flock
# on a file in /tmp, released when the calling shell exits), so two runs never cross-talk.
swarm_claim_domain_id() {
  local id lock
  for id in $(seq 1 100 | shuf); do
    lock="/tmp/swarm-stack-domain-$id.lock"
    exec {SWARM_DOMAIN_FD}>>"$lock" || continue
    if flock -n "$SWARM_DOMAIN_FD"; then
      export ROS_DOMAIN_ID=$id
      return 0
    fi
    exec {SWARM_DOMAIN_FD}>&-
  done
  echo 'error: no free ROS_DOMAIN_ID between 1 and 100 (other runs hold them all); retry later' \
    'or export one' >&2
  return 1
}

# Picks the ROS_DOMAIN_ID of this checkout for an interactive shell (scripts/setup.bash): the
# same in every shell of the checkout, so nodes started in several shells meet. It holds a shared
# lock on the id, which swarm_claim_domain_id's exclusive one respects: ./scripts/test and
# ./scripts/demo never run in a domain that a shell holds. Starts from a hash of the path and
# moves on while a run holds the id.
swarm_shell_domain_id() {
  local id lock offset start
  start=$(($(printf '%s' "$SWARM_ROOT" | cksum | cut -d' ' -f1) % 100))
  for offset in $(seq 0 99); do
    id=$(((start + offset) % 100 + 1))
    lock="/tmp/swarm-stack-domain-$id.lock"
    exec {SWARM_DOMAIN_FD}>>"$lock" || continue
    if flock -n -s "$SWARM_DOMAIN_FD"; then
      export ROS_DOMAIN_ID=$id
      return 0
    fi
    exec {SWARM_DOMAIN_FD}>&-
  done
  echo 'error: no free ROS_DOMAIN_ID between 1 and 100; export one and source again' >&2
  return 1
}

# Claims a ROS_DOMAIN_ID for each pytest-xdist worker of the system tests beyond the first (which
# takes the run's own, ROS_DOMAIN_ID: claim that first) and exports the worker ids, the run's
# first, as SWARM_WORKER_DOMAIN_IDS; tests/conftest.py gives worker gw<K> the K-th.
swarm_claim_worker_domains() {
  local workers=$1 ids=("$ROS_DOMAIN_ID") id fd
  for id in $(seq 1 100 | shuf); do
    [ "${#ids[@]}" -lt "$workers" ] || break
    [ "$id" = "$ROS_DOMAIN_ID" ] && continue
    exec {fd}>>"/tmp/swarm-stack-domain-$id.lock" || continue
    if flock -n "$fd"; then
      ids+=("$id")
    else
      exec {fd}>&-
    fi
  done
  if [ "${#ids[@]}" -lt "$workers" ]; then
    echo "error: only ${#ids[@]} free ROS_DOMAIN_IDs for $workers test workers; retry later" \
      'or set SWARM_TEST_WORKERS=1' >&2
    return 1
  fi
  export SWARM_WORKER_DOMAIN_IDS="${ids[*]}"
}

# The number of pytest-xdist workers for the system tests: SWARM_TEST_WORKERS, or the cores (at
# most 4: each worker flies graphs of a dozen processes).
swarm_test_workers() {
  local workers=${SWARM_TEST_WORKERS:-}
  if [ -z "$workers" ]; then
    workers=$(nproc 2>/dev/null || echo 1)
    [ "$workers" -le 4 ] || workers=4
  fi
  case "$workers" in
    '' | *[!0-9]* | 0) swarm_die "SWARM_TEST_WORKERS must be a whole number of at least 1" \
      "(got '$workers')" ;;
  esac
  echo "$workers"
}

# The system tests (tests/) run in two phases, each with its own JUnit file beside the final one,
# $XML: first the tests that can share the machine, side by side on the workers of
# swarm_test_workers (pytest-xdist, one ROS_DOMAIN_ID each: claim them with
# swarm_claim_worker_domains), into "$XML.parallel"; then the ones marked `serial` (real-time
# flights, tests that set their own load) in one process, into "$XML.serial". The names keep
# $XML's path, so the pytest of either phase is found by it.
#
#   swarm_system_tests_phase parallel|serial XML [pytest arguments]
#
# A `-m` among the arguments would replace the phase's own. Returns pytest's status.
swarm_system_tests_phase() {
  local phase=$1 xml=$2 workers xdist=()
  shift 2
  rm -f "$xml" "$xml.$phase"
  if [ "$phase" = parallel ]; then
    workers=$(swarm_test_workers) || return 4
    [ "$workers" -le 1 ] || xdist=(-n "$workers" --dist loadgroup)
    swarm_log "system tests that share the machine, on $workers workers"
    python -m pytest tests -q -rfE -p no:cacheprovider -m 'not serial' "${xdist[@]}" \
      --junit-xml="$xml.parallel" "$@"
  else
    swarm_log "system tests that run alone (marked serial)"
    python -m pytest tests -q -rfE -p no:cacheprovider -m serial --junit-xml="$xml.serial" "$@"
  fi
}

# Writes XML from the two phases' files (only when both wrote one: a killed pytest wrote none,
# and its run must not pass for complete) and returns the run's status from the phases':
# 0, 1 (a test failed), 5 (no test ran in either), or that of a pytest that stopped (2, 3, 4, or
# killed).
#
#   swarm_system_tests_result XML PARALLEL_STATUS SERIAL_STATUS
swarm_system_tests_result() {
  local xml=$1 parallel=$2 serial=$3 status
  if python "$SWARM_ROOT/scripts/lib/junit_merge.py" "$xml" "$xml.parallel" "$xml.serial"; then
    rm -f "$xml.parallel" "$xml.serial"
  fi
  for status in "$parallel" "$serial"; do
    case "$status" in 0 | 1 | 5) ;; *) return "$status" ;; esac
  done
  if [ "$parallel" = 1 ] || [ "$serial" = 1 ]; then
    return 1
  fi
  if [ "$parallel" = 5 ] && [ "$serial" = 5 ]; then
    return 5
  fi
  return 0
}

# Both phases, one after the other, into XML: swarm_system_tests XML [pytest arguments].
swarm_system_tests() {
  local xml=$1 parallel=0 serial=0
  shift
  swarm_system_tests_phase parallel "$xml" "$@" || parallel=$?
  swarm_system_tests_phase serial "$xml" "$@" || serial=$?
  swarm_system_tests_result "$xml" "$parallel" "$serial"
}
