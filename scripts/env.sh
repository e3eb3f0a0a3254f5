# Source this file (bash) to enter the workspace environment: the venv, install/setup.bash,
# localhost-only discovery and a ROS_DOMAIN_ID of its own unless one is set already.
#   source scripts/env.sh
_jam_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
if [ ! -f "$_jam_root/install/setup.bash" ]; then
  echo "env.sh: the workspace is not built yet: run 'make setup' first." >&2
  return 1 2>/dev/null || exit 1
fi
if [ -x "$_jam_root/.venv/bin/python" ]; then
  # shellcheck disable=SC1091
  source "$_jam_root/.venv/bin/activate"
  # The venv is laid out like a ROS prefix; install/setup.bash prepends the workspace to it.
  export AMENT_PREFIX_PATH="$_jam_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$_jam_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
fi
# shellcheck disable=SC1091
source "$_jam_root/install/setup.bash"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  # A domain of its own per shell (1-100), so two shells on one machine do not cross-talk.
  export ROS_DOMAIN_ID=$(( ($$ % 100) + 1 ))
fi
export JAMMING_WS="$_jam_root"
# `jamming` and `jamming-design` on PATH (they run the installed ROS executables).
case ":$PATH:" in *":$_jam_root/scripts/bin:"*) ;; *) export PATH="$_jam_root/scripts/bin:$PATH" ;; esac
unset _jam_root
