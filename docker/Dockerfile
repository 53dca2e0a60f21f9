# Full ROS 2 Kilted image with this workspace built by the image's own ROS (not the PyPI wheels):
# `ros2 run jaw_sim_pkg rig`, `ros2 launch jaw_sim_pkg rig.launch.py`, `ros2 service call`,
# `ros2 bag info` all work here.
#
#   docker build -f docker/Dockerfile -t jaw-rig .          (from the repository root)
#   docker run --rm -it jaw-rig ros2 run jaw_sim_pkg rig --ros-args -p initial_force:=100
FROM ros:kilted

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-numpy python3-scipy python3-pip \
        ros-kilted-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*
RUN pip3 install --no-cache-dir --break-system-packages \
        mcap mcap-ros2-support pandas matplotlib tqdm

COPY . /jaw_rig
WORKDIR /jaw_rig/ros2_ws
RUN rm -rf build install log \
    && source /opt/ros/kilted/setup.bash \
    && colcon build

# DDS on loopback inside the container too; override with docker run -e ...
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    ROS_DOMAIN_ID=42

ENTRYPOINT ["/jaw_rig/docker/entrypoint.sh"]
CMD ["bash"]
