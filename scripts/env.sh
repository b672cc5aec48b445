# Source this file (". scripts/env.sh") to use engraver_ros from a shell after `make install`:
# it activates the venv and makes the venv an ament prefix, so that ament_index_python
# (and `ros2 run`, where the CLI exists) find the package and its share/ files.
_engraver_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
if [ ! -x "$_engraver_root/.venv/bin/python" ]; then
    echo "engraver_ros: run 'make install' first (no .venv in $_engraver_root)" >&2
    return 1 2>/dev/null || exit 1
fi
. "$_engraver_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# Keep DDS traffic on this machine unless told otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# UDP on loopback, not shared memory: a node stalled for a second (stopped, or starved of
# CPU) can break Fast DDS's shared-memory port for good (see engraver_ros.launcher.dds.DEFAULT_TRANSPORT).
export FASTDDS_BUILTIN_TRANSPORTS="${FASTDDS_BUILTIN_TRANSPORTS:-UDPv4?sockets_size=4MB}"
# Reliable writers' heartbeat every 0.1 s, not 3 s: a stopping node waits for its readers'
# acknowledgements, which come only when a heartbeat asks (see config/fastdds_profile.xml).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_engraver_root/config/fastdds_profile.xml}"
# lockstep is latency-bound: publish in the caller's thread, as bringup does
export RMW_FASTRTPS_PUBLICATION_MODE="${RMW_FASTRTPS_PUBLICATION_MODE:-SYNCHRONOUS}"
unset _engraver_root
