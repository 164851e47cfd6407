"""Launch tyre_node with the shipped parameters: ``ros2 launch tyre_ros tyre_node.launch.py``.

Arguments: ``namespace`` (default empty, e.g. ``namespace:=car1`` for ``/car1/fl/wrench``),
``params_file`` (default: the installed ``config/tyre_node.yaml``) and ``use_sim_time``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory('tyre_ros'), 'config', 'tyre_node.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the node and of all its topics'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file for tyre_node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Stamp wrenches with /clock time'),
        Node(
            package='tyre_ros',
            executable='tyre_node',
            name='tyre_node',
            namespace=LaunchConfiguration('namespace'),
            parameters=[
                LaunchConfiguration('params_file'),
                {'use_sim_time': ParameterValue(LaunchConfiguration('use_sim_time'),
                                                value_type=bool)},
            ],
            output='screen',
            emulate_tty=True,
        ),
    ])
