"""replay_node over real DDS: pump -> recorder -> file -> replay -> subscriber gives every
sample back bit-identical and in order, with the recorded timing; rate, topic filter, start
offset and /clock; rosbag2 bags; a broken file is played up to the break, then reported."""

from __future__ import annotations

import signal
import struct
import time
from pathlib import Path

import numpy as np
import pytest

from igp_sim.recording.dataset import load_recording
from igp_sim.recording.reader import McapScanner
from igp_sim.recording.synthetic import RECORDING_START_NS, SyntheticPump, write_recording

ROS_DOMAIN_ID = 55
REPLAY = 'igp_sim.nodes.replay_node'
RECORDER = 'igp_sim.nodes.recorder_node'
T0 = RECORDING_START_NS


class Sink:
    """An in-test node taking raw messages: ``got[topic]`` = [(bytes, receive time ns)]."""

    def __init__(self, context, topics: dict[str, type], use_sim_time: bool = False) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        overrides = [Parameter('use_sim_time', value=True)] if use_sim_time else []
        self.node = rclpy.create_node('sink', context=context, parameter_overrides=overrides)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.got: dict[str, list[tuple[bytes, int]]] = {t: [] for t in topics}
        qos = QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE)
        self.subs = [self.node.create_subscription(
            msg_type, topic,
            lambda data, info, topic=topic: self.got[topic].append(
                (data, info['received_timestamp'])), qos, raw=True)
            for topic, msg_type in topics.items()]

    def spin_until(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def recorded(paths) -> dict[str, list[tuple[bytes, int]]]:
    out: dict[str, list[tuple[bytes, int]]] = {}
    for path in paths:
        for message in McapScanner(path).messages():
            out.setdefault(message.topic, []).append((message.data, message.log_time))
    return out


def synthetic_file(path: Path, seconds: float = 2.0, chunk_size: int = 100_000) -> Path:
    """100 Hz of pressure and 10 Hz of speed, log times from T0."""
    return write_recording(path, seconds, chunk_size)


def assert_timing(received: list[int], recorded_times: list[int], rate: float = 1.0) -> None:
    """Receive times follow the recorded log times (scaled by 1/rate): the median within 3 ms,
    nine messages in ten within 10 ms, none 0.1 s off, and the last ten within 3 ms at the
    median (a stall is caught up; the schedule does not drift).

    A bound on the maximum alone would test the machine: the host deschedules this VM's vCPUs
    for 10-30 ms at idle (a thread sleeping 1 ms wakes that late, and so is every message due
    meanwhile; ``benchmarks/replay_timing.py`` prints both) and once for 62 ms in a full
    suite, when the messages due in it arrived 62, 53, 43, 34, ... ms late as the player caught
    up, and the rest on time.
    """
    got = (np.asarray(received) - received[0]) / 1e9
    want = (np.asarray(recorded_times) - recorded_times[0]) / 1e9 / rate
    error = np.abs(got - want)
    assert np.median(error) < 0.003, error
    assert np.mean(error < 0.010) >= 0.9, error
    assert np.max(error) < 0.1, error
    assert np.median(error[-10:]) < 0.003, error


@pytest.fixture()
def float64_types():
    from std_msgs.msg import Float64, Float64MultiArray
    return Float64MultiArray, Float64


def test_pump_recorder_replay_round_trip(tmp_path, rclpy_context, launch_node, float64_types):
    from diagnostic_msgs.msg import DiagnosticArray
    array, _ = float64_types
    output = tmp_path / 'pump.mcap'
    pump = launch_node('igp_sim.nodes.pump_node', ready=None)
    try:  # a pump left publishing would cross-talk into the later tests of this module
        pump.wait_for('ready:', timeout=120)  # a cold numba cache compiles first
        recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                               "topics:=['pressure', 'volume', '/diagnostics']")
        recorder.wait_for('recording /pressure')
        recorder.wait_for('recording /volume')
        recorder.wait_for('stored ', timeout=30)  # the pump's parameters (slow when loaded)
        time.sleep(1.5)
        assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    finally:
        pump.stop(signal.SIGINT)
    file = recorded([output])
    assert len(file['/pressure']) > 100 and len(file['/volume']) > 100
    # the recorder stored the pump's parameters, and the analysis finds them
    recording = load_recording([output])
    assert recording.parameter('node') == '/pump_node'
    assert recording.parameter('teeth_pinion') == '13'
    assert recording.lost_messages == 0 and recording.problems == []

    sink = Sink(rclpy_context, {'/pressure': array, '/volume': array,
                                '/diagnostics': DiagnosticArray})
    try:
        replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={output}')
        total = sum(len(v) for v in file.values())
        assert sink.spin_until(lambda: sum(len(v) for v in sink.got.values()) >= total, 30)
        assert replay.proc.wait(15) == 0, replay.output()
        sink.spin_for(0.2)
    finally:
        sink.close()
    # the replay recorded again keeps the recorded pump's parameters, not the player's (the
    # replay loops until the recorder has asked replay_node for them, then stops)
    again = tmp_path / 'again.mcap'
    rerecorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={again}', '-p',
                             "topics:=['pressure:std_msgs/msg/Float64MultiArray']")
    replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={output}', '-p', 'loop:=true')
    try:
        rerecorder.wait_for('stored ', timeout=30)
    finally:
        assert replay.stop(signal.SIGINT) == 0, replay.output()
    assert rerecorder.stop(signal.SIGINT) == 0, rerecorder.output()
    replayed = load_recording([again])
    assert replayed.parameter('teeth_pinion') == '13', rerecorder.output()
    assert replayed.parameter('node') == '/pump_node'
    assert replayed.parameter('replayed_by') == '/replay_node'
    for topic, messages in file.items():
        assert [d for d, _ in sink.got[topic]] == [d for d, _ in messages], topic
    # every sample, in order: the t column runs on the pump's exact grid without gaps
    rows = np.concatenate([np.frombuffer(d[-(200 * 4 * 8):], dtype='<f8').reshape(-1, 4)
                           for d, _ in sink.got['/pressure']])
    steps = np.diff(rows[:, 0])
    period = np.median(steps)
    assert period > 0 and np.max(np.abs(steps - period)) < 1e-12  # t = k / sample_rate
    assert_timing([t for _, t in sink.got['/pressure']], [t for _, t in file['/pressure']])


def test_rate_filter_offset_and_clock(tmp_path, rclpy_context, launch_node, float64_types):
    from rosgraph_msgs.msg import Clock
    array, scalar = float64_types
    path = synthetic_file(tmp_path / 'syn.mcap', seconds=2.0)
    file = recorded([path])
    sink = Sink(rclpy_context, {'/pressure': array, '/speed': scalar, '/clock': Clock},
                use_sim_time=True)
    try:
        replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={path}', '-p', 'rate:=2.0',
                             '-p', 'start_offset:=1.0', '-p', "topics:=['pressure']", '-p',
                             'publish_clock:=true', '-p', 'delay:=0.5')
        expected = [m for m in file['/pressure'] if m[1] >= T0 + 1_000_000_000]
        assert sink.spin_until(lambda: len(sink.got['/pressure']) >= len(expected), 20)
        sim_now = sink.node.get_clock().now().nanoseconds
        assert replay.proc.wait(15) == 0, replay.output()
    finally:
        sink.close()
    assert [d for d, _ in sink.got['/pressure']] == [d for d, _ in expected]
    assert sink.got['/speed'] == []  # filtered out
    assert_timing([t for _, t in sink.got['/pressure']], [t for _, t in expected], rate=2.0)
    clock = []
    for data, _ in sink.got['/clock']:  # builtin_interfaces/Time: int32 sec, uint32 nanosec
        sec, nanosec = struct.unpack_from('<iI', data, 4)
        clock.append(sec * 1_000_000_000 + nanosec)
    assert len(clock) > 20 and clock == sorted(clock)
    assert T0 + 1_000_000_000 <= clock[0] and clock[-1] <= T0 + 2_100_000_000
    # a node with use_sim_time follows the recording's time
    assert T0 + 1_000_000_000 <= sim_now <= T0 + 2_100_000_000


def test_rosbag2_bag_folder_plays(tmp_path, rclpy_context, launch_node, float64_types):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    array, _ = float64_types
    store = get_typestore(Stores.ROS2_JAZZY)
    pump = SyntheticPump()
    sent = [pump.message_bytes(i) for i in range(50)]
    bag = tmp_path / 'rosbag2_bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/pressure', 'std_msgs/msg/Float64MultiArray',
                                           typestore=store)
        for i, data in enumerate(sent):
            writer.write(connection, T0 + i * 10_000_000, data)
    sink = Sink(rclpy_context, {'/pressure': array})
    try:
        replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={bag}', '-p', 'delay:=0.5')
        assert sink.spin_until(lambda: len(sink.got['/pressure']) >= len(sent), 20)
        assert replay.proc.wait(15) == 0, replay.output()
    finally:
        sink.close()
    assert [d for d, _ in sink.got['/pressure']] == sent


def test_truncated_file_plays_up_to_the_break_then_names_it(tmp_path, rclpy_context,
                                                            launch_node, float64_types):
    from mcap.reader import make_reader
    array, _ = float64_types
    path = synthetic_file(tmp_path / 'whole.mcap', seconds=1.0, chunk_size=60_000)
    with open(path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    cut = chunks[2].chunk_start_offset + 100
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(path.read_bytes()[:cut])
    before = [d for d, t in recorded([path])['/pressure'] if t <= chunks[1].message_end_time]
    sink = Sink(rclpy_context, {'/pressure': array})
    try:
        replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={broken}', '-p', 'delay:=0.5')
        code = replay.proc.wait(20)
        sink.spin_for(0.3)
    finally:
        sink.close()
    assert code == 1, replay.output()
    assert f'{broken}: truncated record' in replay.output()
    assert f'at byte {chunks[2].chunk_start_offset}' in replay.output()
    assert [d for d, _ in sink.got['/pressure']] == before


def test_missing_file_is_a_clear_error(launch_node):
    replay = launch_node(REPLAY, '--ros-args', '-p', 'file:=/no/such/run.mcap', ready=None)
    assert replay.proc.wait(30) == 2
    assert 'replay_node: error: parameter file: /no/such/run.mcap: no such file' in \
        replay.output()


def test_loop_plays_again_until_sigint(tmp_path, rclpy_context, launch_node, float64_types):
    array, _ = float64_types
    path = synthetic_file(tmp_path / 'short.mcap', seconds=0.3)
    once = [d for d, _ in recorded([path])['/pressure']]
    sink = Sink(rclpy_context, {'/pressure': array})
    try:
        replay = launch_node(REPLAY, '--ros-args', '-p', f'file:={path}', '-p', 'loop:=true',
                             '-p', 'delay:=0.5', '-p', 'rate:=3.0')
        assert sink.spin_until(lambda: len(sink.got['/pressure']) >= 3 * len(once), 20)
        assert replay.stop(signal.SIGINT) == 0, replay.output()
    finally:
        sink.close()
    got = [d for d, _ in sink.got['/pressure']]
    assert got[:3 * len(once)] == once * 3
