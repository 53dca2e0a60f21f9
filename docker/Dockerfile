# The rig on a full ROS 2 Kilted: `ros2 run`, `ros2 launch`, `ros2 service call`, `ros2 bag`.
#
#   docker build -f docker/Dockerfile -t jaw-rig .                 (from the repository root)
#   docker run --rm -it --name rig --network host -v "$PWD/bags:/jaw_rig/bags" jaw-rig \
#       ros2 run jaw_sim_pkg rig --ros-args -p initial_force:=100 -p live_view:=true
#   docker exec rig trigger arm --threshold 100                    (in a second terminal)
# (--network host: the live view listens on 127.0.0.1 only, which is the host's loopback only
# with the host's network; Foxglove on the host then opens ws://localhost:8765)
#
# ROS 2 comes from the image (apt).  The Python packages come from requirements.lock, and only
# from it: a venv over the image's Python that still sees apt's ROS (--system-site-packages)
# takes the runtime section of requirements.in with every version fixed by the lock
# (`pip install -c requirements.lock`).  The venv's numpy therefore shadows apt's numpy 1.26,
# apt's scipy is shadowed by the lock's scipy built for that numpy, and colcon, run by the
# venv's Python, builds jaw_interfaces against the numpy headers it runs with and writes the
# venv's Python into the executables' #! lines.  Each executable (rig, trigger, summary, ...)
# is also a command on PATH that sources ROS first, so `docker exec` needs no shell.  tests/test_docker_deps.py checks this file
# against the lock and the imports of the executables (no Docker engine needed).  pip's
# resolver, asked for CPython 3.12 on manylinux x86_64 (the image's), finds a wheel for each
# of the 21 pinned distributions of that set (2026-12-15).
FROM ros:kilted

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# python3-venv/-dev for the venv and the interface build; no apt python3-<library>: the lock
# provides every Python library (apt's would be a second, drifting copy)
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-venv python3-dev \
        ros-kilted-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

ENV VIRTUAL_ENV=/opt/jaw_venv
ENV PATH=/opt/jaw_venv/bin:$PATH
COPY requirements.in requirements.lock docker/runtime_requirements.py /tmp/jaw_requirements/
RUN python3 -m venv --system-site-packages "$VIRTUAL_ENV" \
    && cd /tmp/jaw_requirements \
    && python3 runtime_requirements.py requirements.in > runtime.txt \
    && pip install --no-cache-dir --ignore-installed --only-binary=:all: \
        -c requirements.lock -r runtime.txt \
    && source /opt/ros/kilted/setup.bash \
    && python3 -c "import numba, numpy, scipy, pandas, matplotlib, mcap_ros2, foxglove, rclpy; \
from rcl_interfaces.msg import ParameterValue; print('numpy', numpy.__version__)" \
    && rm -rf /tmp/jaw_requirements

COPY . /jaw_rig
WORKDIR /jaw_rig/ros2_ws
RUN rm -rf build install log \
    && source /opt/ros/kilted/setup.bash \
    && python3 "$(command -v colcon)" build \
        --cmake-args -DPython3_EXECUTABLE="$VIRTUAL_ENV/bin/python3" \
    && head -1 install/jaw_sim_pkg/lib/jaw_sim_pkg/rig | grep -q "$VIRTUAL_ENV/bin/python" \
    && for exe in install/jaw_sim_pkg/lib/jaw_sim_pkg/*; do \
        printf '#!/bin/sh\nexec /jaw_rig/docker/entrypoint.sh %s "$@"\n' \
            "/jaw_rig/ros2_ws/$exe" > "/usr/local/bin/$(basename "$exe")" \
        && chmod +x "/usr/local/bin/$(basename "$exe")"; done

# Bags go to /jaw_rig/bags (mount a host folder there: -v "$PWD/bags:/jaw_rig/bags").
WORKDIR /jaw_rig
RUN mkdir -p bags
VOLUME /jaw_rig/bags

# DDS on loopback inside the container too; override with docker run -e ...
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
    ROS_DOMAIN_ID=42

ENTRYPOINT ["/jaw_rig/docker/entrypoint.sh"]
CMD ["bash"]
