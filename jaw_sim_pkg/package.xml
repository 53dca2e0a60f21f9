<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>jaw_sim_pkg</name>
  <version>0.1.0</version>
  <description>Simulated jaw unloading rig: forward-dynamic jaw model (Slager et al. 1997) coupled to a model of the unloading device, as ROS 2 nodes.</description>
  <maintainer email="jaw-rig@example.org">Jaw Rig Team</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>jaw_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Python libraries: the runtime section of requirements.in, by their rosdep keys.
       mcap, foxglove-sdk, emcee and threadpoolctl have no rosdep key (mcap comes with mcap-ros2-support's pip key);
       the versions are those of requirements.lock, which docker/Dockerfile installs.
       tests/test_docker_deps.py checks this list against requirements.in. -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-pandas</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-websocket</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
