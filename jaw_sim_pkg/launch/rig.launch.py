"""Launch the simulated jaw unloading rig (needs a full ROS 2 install with launch_ros)."""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    """Start the `rig` executable of jaw_sim_pkg with an initial_force argument (N)."""
    initial_force = LaunchConfiguration('initial_force')
    return LaunchDescription([
        DeclareLaunchArgument(
            'initial_force', default_value='100.0',
            description='Static bite force before release (N)'),
        Node(
            package='jaw_sim_pkg',
            executable='rig',
            name='rig',
            output='screen',
            parameters=[{'initial_force': ParameterValue(initial_force, value_type=float)}],
        ),
    ])
