#!/usr/bin/env bash
# Source the image's ROS 2 and the workspace built in the image, then run the command.
# Also the target of /usr/local/bin/<executable>, so `docker exec <container> trigger arm`
# (which runs no entrypoint) finds ROS and the workspace too.
set -e
source /opt/ros/kilted/setup.bash
source /jaw_rig/ros2_ws/install/setup.bash
exec "$@"
