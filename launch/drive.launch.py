"""A drive in closed loop: ``ros2 launch igp_sim drive.launch.py [name:=value ...]``.

Starts pump_node with the orifice outlet circuit (``circuit: orifice``: the outlet pressure is
a state, fed by the delivered flow and drained through ``load_area``), pressure_controller
(a PI controller holding the outlet pressure on ``delivery`` at its ``setpoint`` by publishing
``speed``) and recorder_node recording ``delivery``, ``speed``, ``pressure`` and ``load_area``.
A load step is a message on ``load_area`` (or a parameter set of the pump), e.g.
``ros2 topic pub --once -w 2 load_area std_msgs/msg/Float64 "{data: 2.0e-6}"`` (docs/drive.md).

Arguments:
  namespace                namespace of the nodes and their topics (default: none)
  params_file              ROS 2 params file of the pump (default: the installed
                           config/pump.yaml); its circuit is set to orifice
  controller_params_file   ROS 2 params file of the controller (default: the installed
                           config/controller.yaml)
  use_sim_time             all three nodes follow /clock (default: false): the loop then
                           runs in lockstep with whoever publishes /clock
  output                   the recorder's output: NAME.mcap, a bag folder, or empty for
                           ./igp_<date-time>.mcap (default: empty)
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare

#: What the recorder records: the loop's signals and the load.
RECORDED = ['delivery', 'speed', 'pressure', 'load_area']


def generate_launch_description() -> LaunchDescription:
    """pump_node (orifice circuit), pressure_controller and recorder_node, one namespace.

    Paths are passed as strings (``ParameterValue(..., value_type=str)``): launch would read
    ``output:=2024.mcap``-like values as YAML otherwise.
    """
    default_params = PathJoinSubstitution([FindPackageShare('igp_sim'), 'config', 'pump.yaml'])
    default_controller = PathJoinSubstitution([FindPackageShare('igp_sim'), 'config',
                                               'controller.yaml'])
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and their topics'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file of pump_node (circuit: orifice '
                                          'is set on top of it)'),
        DeclareLaunchArgument('controller_params_file', default_value=default_controller,
                              description='ROS 2 params file of pressure_controller'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock instead of the system clock'),
        DeclareLaunchArgument('output', default_value='',
                              description='recorder output: NAME.mcap, a bag folder, or empty '
                                          'for ./igp_<date-time>.mcap'),
        Node(package='igp_sim', executable='pump_node', name='pump_node', namespace=namespace,
             output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('params_file'),
                         {'circuit': 'orifice', 'use_sim_time': use_sim_time}]),
        Node(package='igp_sim', executable='pressure_controller', name='pressure_controller',
             namespace=namespace, output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('controller_params_file'),
                         {'use_sim_time': use_sim_time}]),
        Node(package='igp_sim', executable='recorder_node', name='recorder_node',
             namespace=namespace, output='screen', emulate_tty=True,
             parameters=[{'output': ParameterValue(LaunchConfiguration('output'), value_type=str),
                          'topics': RECORDED, 'use_sim_time': use_sim_time}]),
    ])
