#!/usr/bin/env bash
# Source the image's ROS 2 and the workspace built in the image, then run the command.
set -e
source /opt/ros/kilted/setup.bash
source /jaw_rig/ros2_ws/install/setup.bash
exec "$@"
