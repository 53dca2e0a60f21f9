"""
Launch the simulated jaw unloading rig (needs a full ROS 2 install with launch_ros).

    ros2 launch jaw_sim_pkg rig.launch.py initial_force:=100 auto_trigger:=true realtime:=false

Starts the `rig` executable (simulator, device and recorder nodes in one process) with the
rig's main parameters; every other parameter of rig.config keeps its default.  Trigger it
with `ros2 run jaw_sim_pkg trigger arm --threshold 100` (or auto_trigger:=true).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

# (name, default, type, description); units as at the rig's command line
ARGUMENTS = (
    ('initial_force', '100.0', float, 'static bite force before the release (N)'),
    ('mouth_opening', '33.5', float, 'incisor opening during the static bite (mm)'),
    ('travel_distance', '3.7', float, 'free travel of the lower bar to its end stop (mm)'),
    ('free_jaw', 'false', bool, 'the jaw moves without the lower bar'),
    ('sample_rate_hz', '10000.0', float, 'sensor sample rate, 10000/k Hz'),
    ('noise', 'false', bool, 'sensor noise, low-pass, quantization and calibration errors'),
    ('seed', '0', int, 'seed of every random stream'),
    ('auto_trigger', 'false', bool, 'arm the solenoid at initial_force by itself'),
    ('trials', '1', int, 'trials to run before the rig exits'),
    ('realtime', 'true', bool, 'pace simulated time to the wall clock'),
    ('bag_path', '', str, 'MCAP file ("" = bags/<timestamp>_<condition>.mcap, "none")'),
    ('live_view', 'false', bool, 'Foxglove WebSocket live view on 127.0.0.1'),
    ('live_view_port', '8765', int, 'port of the live view'),
)


def generate_launch_description():
    """Declare the arguments and start the `rig` executable of jaw_sim_pkg with them."""
    declared = [DeclareLaunchArgument(name, default_value=default, description=text)
                for name, default, _, text in ARGUMENTS]
    parameters = {name: ParameterValue(LaunchConfiguration(name), value_type=kind)
                  for name, _, kind, _ in ARGUMENTS}
    return LaunchDescription(declared + [
        # no name=: a node-name remap would rename all three nodes of the process; without it
        # launch_ros scopes the parameters to /** and the rig reads them
        Node(package='jaw_sim_pkg', executable='rig', output='screen', parameters=[parameters]),
    ])
