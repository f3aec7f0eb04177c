# shellcheck shell=bash
# Enters the workspace's environment in the calling shell: the one ./scripts/test, ./scripts/demo
# and ./scripts/bench use.
#
#   source scripts/setup.bash
#
# Creates .venv and builds the workspace first when they are missing or out of date (the same
# steps as ./scripts/test), then activates the venv, puts ROS 2 (the wheels in the venv, or
# /opt/ros/jazzy) and install/ on the ament and CMake paths, and keeps DDS discovery on localhost.
# Unless ROS_DOMAIN_ID is set already, every shell that sources this file from one checkout gets
# the same ROS_DOMAIN_ID (so nodes started in several shells meet), one that the isolated runs of
# ./scripts/test and ./scripts/demo then leave alone. Returns non-zero, with the reason, when a
# step fails.

if [ -z "${BASH_VERSION:-}" ]; then
  echo 'error: scripts/setup.bash is for bash; run bash, then source it' >&2
  return 1 2>/dev/null || exit 1
fi
if [ "${BASH_SOURCE[0]}" = "$0" ]; then
  echo "error: source this file ('source scripts/setup.bash'), do not run it" >&2
  exit 1
fi

_swarm_setup() {
  local env_sh had_u=0
  env_sh="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/lib/env.sh"
  # Install and build in a subshell: its errors end the subshell, not the user's shell.
  (
    set -euo pipefail
    # shellcheck source=lib/env.sh
    . "$env_sh"
    swarm_setup_venv
    swarm_activate
    swarm_install_ros2_standin
    swarm_build
  ) || return 1
  case $- in *u*) had_u=1 ;; esac
  # shellcheck source=lib/env.sh
  . "$env_sh"
  swarm_activate
  swarm_source_install
  export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
  export PYTHONUNBUFFERED=1
  # The id's lock is held by this shell (an open file descriptor) for as long as it lives.
  if [ -z "${ROS_DOMAIN_ID:-}" ] && ! swarm_shell_domain_id; then
    [ "$had_u" = 1 ] || set +u
    return 1
  fi
  [ "$had_u" = 1 ] || set +u
  swarm_log "environment ready: ROS_DOMAIN_ID=$ROS_DOMAIN_ID," \
    "ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE, underlay $SWARM_UNDERLAY"
}

_swarm_setup
_swarm_setup_status=$?
unset -f _swarm_setup
# shellcheck disable=SC2248
return $_swarm_setup_status
