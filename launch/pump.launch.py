"""Start one pump_node: ``ros2 launch igp_sim pump.launch.py [name:=value ...]``.

Arguments:
  namespace     namespace of the node and its topics, e.g. ``/bench1`` (default: none)
  params_file   ROS 2 params file of the pump (default: the installed config/pump.yaml)
  use_sim_time  follow /clock instead of the system clock (default: false)
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """pump_node with the three arguments above."""
    default_params = PathJoinSubstitution([FindPackageShare('igp_sim'), 'config', 'pump.yaml'])
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of pump_node and its topics'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file of pump_node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock instead of the system clock'),
        Node(package='igp_sim', executable='pump_node', name='pump_node',
             namespace=LaunchConfiguration('namespace'), output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('params_file'),
                         {'use_sim_time': LaunchConfiguration('use_sim_time')}]),
    ])
