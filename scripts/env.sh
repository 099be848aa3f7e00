# Source this file: the environment every bi3d script, test and node starts from.
# Keeps DDS on loopback with the project's Fast DDS profile unless you set otherwise:
#   ROS_AUTOMATIC_DISCOVERY_RANGE  (LOCALHOST here; SUBNET to talk to other machines)
#   FASTRTPS_DEFAULT_PROFILES_FILE (bi3d's shared-memory + 127.0.0.1 profile)
#   RMW_IMPLEMENTATION             (rmw_fastrtps_cpp)
# and puts the project's virtual environment (if there is one) first on PATH.
# bi3d_ros.dds.apply_network_defaults() applies the same defaults inside Python.

BI3D_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export BI3D_ROOT
BI3D_VENV="${BI3D_VENV:-$BI3D_ROOT/.venv}"
export BI3D_VENV

if [[ -x "$BI3D_VENV/bin/python" && ":$PATH:" != *":$BI3D_VENV/bin:"* ]]; then
  export PATH="$BI3D_VENV/bin:$PATH"
fi
if [[ -d "$BI3D_VENV/share/bi3d_msgs" && ":${AMENT_PREFIX_PATH:-}:" != *":$BI3D_VENV:"* ]]; then
  export AMENT_PREFIX_PATH="$BI3D_VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if [[ "$ROS_AUTOMATIC_DISCOVERY_RANGE" == "LOCALHOST" && -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" \
      && -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="$BI3D_ROOT/src/bi3d_ros/bi3d_ros/resources/fastdds_localhost.xml"
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
