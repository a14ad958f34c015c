# Source this file to get the run-time environment of the Python ROS 2 peers:
# the venv's ROS 2 plus the fiber_ends_msgs package built by setup_python_env.sh.
# Traffic stays on loopback; pick your own ROS_DOMAIN_ID before sourcing if needed.
_fe_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
_fe_venv="$_fe_root/.venv"
_fe_msg="$_fe_root/tests/.build/msg-install"
export AMENT_PREFIX_PATH="$_fe_msg:$_fe_venv"
export LD_LIBRARY_PATH="$_fe_msg/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export PYTHONPATH="$_fe_msg/lib/python3.11/site-packages${PYTHONPATH:+:$PYTHONPATH}"
export PATH="$_fe_venv/bin:$PATH"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
unset _fe_root _fe_venv _fe_msg
