# Source me: `source ros2_ws/setup.bash` gives a shell with the project venv, the workspace overlay,
# the pantilt Fast DDS profile, localhost-only discovery and one OpenBLAS thread (override by exporting
# before sourcing).
_pantilt_ws="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
_pantilt_root="$(dirname "$_pantilt_ws")"
if [ ! -f "$_pantilt_ws/install/setup.bash" ] || [ ! -x "$_pantilt_root/.venv/bin/python" ]; then
  echo "pantilt: not set up yet; run 'make setup' (or scripts/setup.sh) first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_pantilt_root/.venv/bin/activate"
# shellcheck disable=SC1091
source "$_pantilt_ws/install/setup.bash"
export PANTILT_WS="$_pantilt_ws"
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_pantilt_ws/config/fastdds_profile.xml}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# numpy's OpenBLAS: one thread (its per-core workers spin after every call; docs/hardware.md)
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
unset _pantilt_ws _pantilt_root
