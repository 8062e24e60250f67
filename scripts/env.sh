# Source me: puts .venv on PATH, registers it with ament and keeps DDS on this machine.
_igp_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
export PATH="$_igp_root/.venv/bin:$_igp_root/.venv/lib/igp_sim:$PATH"
export AMENT_PREFIX_PATH="$_igp_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-37}
unset _igp_root
