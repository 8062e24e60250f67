"""A test bench: a pressure source and recorder_node, ``ros2 launch igp_sim bench.launch.py``.

The source is pump_node, or, with ``replay:=FILE``, replay_node playing a recording.

Arguments:
  namespace     namespace of the nodes and their topics, e.g. ``/bench1`` (default: none)
  params_file   ROS 2 params file of the pump (default: the installed config/pump.yaml)
  use_sim_time  follow /clock instead of the system clock (default: false); with ``replay``,
                replay_node then publishes /clock
  output        the recorder's output: NAME.mcap, a bag folder, or empty for
                ./igp_<date-time>.mcap (default: empty)
  replay        a recording (.mcap file or bag folder) to play instead of running pump_node
                (default: empty = run pump_node); replay_node publishes the recorded topic
                names as they are, so give the namespace the recording was made in
  topics        the topics to record, a YAML list even of one name, e.g.
                ``topics:="[pressure, pressure_true, /diagnostics]"`` (default: empty =
                recorder_node's default list: the pump's topics, ``pressure_true`` and
                ``faults/events`` included, each recorded once a publisher appears)

Both nodes subscribe to ``speed``: a command sent once must wait for both, e.g.
``ros2 topic pub --once -w 2 /bench1/speed std_msgs/msg/Float64 "{data: 120.0}"``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import (
    EqualsSubstitution,
    LaunchConfiguration,
    NotEqualsSubstitution,
    PathJoinSubstitution,
)
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    """pump_node (or replay_node) and recorder_node with the arguments above.

    Paths are passed as strings (``ParameterValue(..., value_type=str)``): launch would read
    ``output:=2024.mcap``-like values as YAML otherwise.
    """
    default_params = PathJoinSubstitution([FindPackageShare('igp_sim'), 'config', 'pump.yaml'])
    namespace = LaunchConfiguration('namespace')
    use_sim_time = LaunchConfiguration('use_sim_time')
    replay = LaunchConfiguration('replay')
    topics = LaunchConfiguration('topics')
    recorder = {'output': ParameterValue(LaunchConfiguration('output'), value_type=str),
                'use_sim_time': use_sim_time}
    return LaunchDescription([
        DeclareLaunchArgument('namespace', default_value='',
                              description='namespace of the nodes and their topics'),
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file of pump_node'),
        DeclareLaunchArgument('use_sim_time', default_value='false',
                              description='follow /clock instead of the system clock'),
        DeclareLaunchArgument('output', default_value='',
                              description='recorder output: NAME.mcap, a bag folder, or empty '
                                          'for ./igp_<date-time>.mcap'),
        DeclareLaunchArgument('replay', default_value='',
                              description='recording to play instead of running pump_node'),
        DeclareLaunchArgument('topics', default_value='',
                              description='topics to record, a YAML list (empty: the '
                                          "recorder's default list)"),
        Node(package='igp_sim', executable='pump_node', name='pump_node', namespace=namespace,
             output='screen', emulate_tty=True,
             parameters=[LaunchConfiguration('params_file'), {'use_sim_time': use_sim_time}],
             condition=IfCondition(EqualsSubstitution(replay, ''))),
        Node(package='igp_sim', executable='replay_node', name='replay_node',
             namespace=namespace, output='screen', emulate_tty=True,
             parameters=[{'file': ParameterValue(replay, value_type=str),
                          'publish_clock': use_sim_time}],
             condition=IfCondition(NotEqualsSubstitution(replay, ''))),
        _recorder(namespace, recorder, IfCondition(EqualsSubstitution(topics, ''))),
        _recorder(namespace, {**recorder, 'topics': topics},
                  IfCondition(NotEqualsSubstitution(topics, ''))),
    ])


def _recorder(namespace: LaunchConfiguration, parameters: dict, condition: IfCondition) -> Node:
    """recorder_node with ``parameters``, started if ``condition`` holds (``topics`` is given
    only when the argument is not empty: launch reads its value as YAML, a list of names).
    """
    return Node(package='igp_sim', executable='recorder_node', name='recorder_node',
                namespace=namespace, output='screen', emulate_tty=True,
                parameters=[parameters], condition=condition)
