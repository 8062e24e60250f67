"""Commands sent once on a bench (pump_node and recorder_node both subscribed to ``speed``)
reach both, when the publisher waits for both subscribers as the docs say (``ros2 topic pub
--once -w 2``); and why the input QoS is reliable volatile, not "best available"."""

from __future__ import annotations

import os
import time

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

ROS_DOMAIN_ID = 54
PUMP = 'igp_sim.nodes.pump_node'
RECORDER = 'igp_sim.nodes.recorder_node'
SAMPLE_RATE = 2000.0


def _spin(executor, seconds: float, until=lambda: False) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        executor.spin_once(timeout_sec=0.02)


def test_input_qos_takes_volatile_and_transient_local_publishers_best_available_does_not(
        rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64

    from igp_sim.nodes.input_qos import INPUT_QOS

    node = rclpy.create_node('qos_probe', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    got: dict[str, list[float]] = {'input': [], 'best_available': []}
    try:
        node.create_subscription(Float64, 'probe', lambda m: got['input'].append(m.data),
                                 INPUT_QOS)
        node.create_subscription(Float64, 'probe', lambda m: got['best_available'].append(
            m.data), QoSProfile(depth=10, durability=DurabilityPolicy.BEST_AVAILABLE))
        volatile = node.create_publisher(Float64, 'probe', 10)
        latched = node.create_publisher(Float64, 'probe', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        _spin(executor, 5.0, lambda: volatile.get_subscription_count() >= 1
              and latched.get_subscription_count() >= 2)
        volatile.publish(Float64(data=1.0))
        latched.publish(Float64(data=2.0))
        _spin(executor, 2.0, lambda: len(got['input']) >= 2 and got['best_available'])
        assert sorted(got['input']) == [1.0, 2.0]
        # resolved at creation with no publisher: transient local, deaf to volatile ones
        assert got['best_available'] == [2.0]
        assert volatile.get_subscription_count() == 1
    finally:
        executor.shutdown()
        node.destroy_node()


def udp_listening(pid: int) -> list[tuple[str, int]]:
    """The (address, port) of every UDP socket of process ``pid`` (from /proc)."""
    import socket
    import struct

    inodes = set()
    for fd in os.listdir(f'/proc/{pid}/fd'):
        try:
            target = os.readlink(f'/proc/{pid}/fd/{fd}')
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    out = []
    with open('/proc/net/udp') as f:
        for line in f.readlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                address, port = fields[1].split(':')
                out.append((socket.inet_ntoa(struct.pack('<I', int(address, 16))),
                            int(port, 16)))
    return out


def publish_once(value: float, wait_for: int) -> None:
    """What ``ros2 topic pub --once -w WAIT_FOR speed std_msgs/msg/Float64`` does: a
    participant of its own, a default-QoS publisher, wait until it matches ``wait_for``
    subscriptions, send once, stay 0.1 s, go.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import Float64

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']),
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('topic_pub_once', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        pub = node.create_publisher(Float64, 'speed', 10)
        _spin(executor, 10.0, lambda: pub.get_subscription_count() >= wait_for)
        assert pub.get_subscription_count() >= wait_for, 'the subscribers never matched'
        pub.publish(Float64(data=value))
        _spin(executor, 0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_commands_sent_once_reach_pump_and_recorder(tmp_path, rclpy_context, launch_node):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    output = tmp_path / 'bench.mcap'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}')
    # discovery is LOCALHOST here: the node's RTPS ports (its advertised locators, in its
    # domain's block of 250) listen on 127.0.0.1 only
    block = 7400 + 250 * int(os.environ['ROS_DOMAIN_ID'])
    rtps = [(address, port) for address, port in udp_listening(recorder.proc.pid)
            if block <= port < block + 250]
    assert rtps and {address for address, _ in rtps} == {'127.0.0.1'}, rtps
    pump = launch_node(PUMP, '--ros-args', '-p', f'sample_rate:={SAMPLE_RATE}', '-p',
                       'publish_rate:=50.0')
    node = rclpy.create_node('bench_driver', context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    rows: list[np.ndarray] = []
    node.create_subscription(
        Float64MultiArray, 'pressure',
        lambda m: rows.append(np.asarray(m.data).reshape(-1, m.layout.dim[1].size)),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    sent = [float(n) for n in range(101, 106)]
    seen: list[float] = []
    try:
        # the pump's stream reaches this subscriber before the first command (discovery of a
        # new participant takes a while on a loaded machine)
        _spin(executor, 20.0, lambda: bool(rows))
        assert rows, pump.output()
        for value in sent:
            publish_once(value, wait_for=2)
            rows.clear()
            _spin(executor, 0.5)  # what queued meanwhile, then 0.1 s of the new speed at least
            angle = np.unwrap(np.concatenate(rows[-5:])[:, 1])
            seen.append(round(float(np.median(np.diff(angle))) * SAMPLE_RATE, 6))
    finally:
        executor.shutdown()
        node.destroy_node()
    assert pump.stop() == 0
    assert recorder.stop() == 0
    with open(output, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        recorded = [m.data for _, channel, _, m in reader.iter_decoded_messages()
                    if channel.topic == '/speed']
    assert (seen, recorded) == (sent, sent), 'pump ran at / recorder stored vs sent'
