"""Launch tyre_node with the shipped parameters: ``ros2 launch tyre_ros tyre_node.launch.py``.

Arguments (``ros2 launch tyre_ros tyre_node.launch.py --show-args`` lists them):

* ``namespace`` (default empty; ``namespace:=car1`` gives ``/car1/fl/wrench``)
* ``params_file`` (default: the installed ``config/tyre_node.yaml``)
* ``use_sim_time`` (default ``false``)
* ``model``, ``tir_file``, ``dynamics``, ``inputs``, ``record_path``: when given, they
  override the params file's ``model``, ``magic_formula.tir_file``, ``dynamics``,
  ``inputs`` and ``record.path``; left empty (the default), the params file decides
* ``log_level`` (default ``info``): the node's ``--log-level``

``vehicle_file`` names a second params file with the ``vehicle.*`` description (for
example the installed ``config/vehicle.yaml``) loaded after ``params_file``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: launch argument -> tyre_node parameter it overrides when not empty
OVERRIDES = (
    ('model', 'model'),
    ('tir_file', 'magic_formula.tir_file'),
    ('dynamics', 'dynamics'),
    ('inputs', 'inputs'),
    ('record_path', 'record.path'),
)


def _node(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    parameters = [arg('params_file')]
    if arg('vehicle_file'):
        parameters.append(arg('vehicle_file'))
    overrides = {param: arg(name) for name, param in OVERRIDES if arg(name)}
    overrides['use_sim_time'] = arg('use_sim_time').strip().lower() in ('true', '1', 'yes')
    parameters.append(overrides)
    return [Node(
        package='tyre_ros',
        executable='tyre_node',
        name='tyre_node',
        namespace=arg('namespace'),
        parameters=parameters,
        ros_arguments=['--log-level', arg('log_level')],
        output='screen',
        emulate_tty=True,
    )]


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory('tyre_ros'), 'config', 'tyre_node.yaml')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='Namespace of the node and of all its topics'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file for tyre_node'),
        DeclareLaunchArgument('vehicle_file', default_value='',
                              description='Optional second params file (vehicle.* keys), '
                                          'e.g. the installed config/vehicle.yaml'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='Use /clock time (true | false)'),
        DeclareLaunchArgument('model', default_value='',
                              description='Tyre model: brush | magic_formula '
                                          '(empty: the params file decides)'),
        DeclareLaunchArgument('tir_file', default_value='',
                              description='.tir property file of the magic_formula model '
                                          '(empty: the params file decides)'),
        DeclareLaunchArgument('dynamics', default_value='',
                              description='steady | relaxation (empty: the params file '
                                          'decides)'),
        DeclareLaunchArgument('inputs', default_value='',
                              description='Input mode: wheel_topics | vehicle (empty: the '
                                          'params file decides)'),
        DeclareLaunchArgument('record_path', default_value='',
                              description='Record every input and output to this MCAP bag '
                                          'directory (empty: the params file decides)'),
        DeclareLaunchArgument('log_level', default_value='info',
                              description='Node log level: debug | info | warn | error | '
                                          'fatal'),
        OpaqueFunction(function=_node),
    ])
