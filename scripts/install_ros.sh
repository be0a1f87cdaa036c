#!/usr/bin/env bash
# Installs ROS 1 from Debian's own archive for `linegraph ros` and tests/test_ros_node.py:
# roscore, rospy, rosbag (record/play) and the message packages the node subscribes to and
# publishes. Idempotent: packages already installed are left alone and the script says so.
# Needs root (CI runs as root). Prints what it installed and how long it took; exit 0 when every
# package is installed afterwards.
#
#   bash scripts/install_ros.sh
set -euo pipefail
start=$SECONDS

# The master, rosbag and rospy, and the Python bindings of every message type the node reads
# (sensor_msgs, geometry_msgs, nav_msgs for DVL odometry) or writes (PoseWithCovarianceStamped,
# Path, MarkerArray, DiagnosticArray, JointState).
packages=(
    ros-core
    python3-rospy
    python3-rosbag
    python3-std-msgs
    python3-geometry-msgs
    python3-nav-msgs
    python3-sensor-msgs
    python3-visualization-msgs
    python3-diagnostic-msgs
)

missing=()
for p in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
        missing+=("$p")
    fi
done

if [ ${#missing[@]} -eq 0 ]; then
    echo "install_ros: all ${#packages[@]} packages already installed: ${packages[*]}"
else
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q
    apt-get install -y -q --no-install-recommends "${missing[@]}"
    echo "install_ros: installed ${missing[*]}"
fi

for p in "${packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed' \
        || { echo "install_ros: FAIL: $p is not installed"; exit 1; }
done
command -v roscore >/dev/null || { echo "install_ros: FAIL: roscore not on PATH"; exit 1; }
command -v rosbag >/dev/null || { echo "install_ros: FAIL: rosbag not on PATH"; exit 1; }
echo "install_ros: ready in $((SECONDS - start)) s (roscore: $(command -v roscore))"
