"""The recorder stores the pump's parameters again after a restart or a parameter change, and
analysis uses the snapshot in force for each part."""

from __future__ import annotations

import signal
import threading
import time

from igp_sim.recording.dataset import load_recording, teeth_parts
from igp_sim.recording.snapshots import SnapshotTracker
from igp_sim.recording.synthetic import SyntheticPump

ROS_DOMAIN_ID = 74
RECORDER = 'igp_sim.nodes.recorder_node'


def test_tracker_fetches_on_a_new_publisher_and_stores_only_changes():
    tracker = SnapshotTracker()
    assert tracker.new_publisher([b'a']) and not tracker.new_publisher([b'a'])
    assert not tracker.new_publisher([])  # the pump went away: no news
    assert not tracker.new_publisher([b'a'])  # ... and came back unchanged
    assert tracker.new_publisher([b'b'])  # restarted: a new publisher
    assert tracker.after_event('/pump_node', {'speed': '1.0'}) is None  # nothing stored yet
    tracker.store({'node': '/pump_node', 'speed': '157.0', 'teeth_pinion': '13'})
    assert tracker.after_event('/other', {'speed': '1.0'}) is None
    assert tracker.after_event('/pump_node', {'speed': '157.0'}) is None  # no change
    assert tracker.after_event('/pump_node', {'speed': '200.0'}, ['teeth_pinion']) == \
        {'node': '/pump_node', 'speed': '200.0'}


class FakePump:
    """A node named pump_node with a teeth_pinion parameter, publishing synthetic pressure
    messages from t = 0 (spun in a thread, so its parameter services answer)."""

    def __init__(self, context, teeth: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray

        self.pump = SyntheticPump(teeth_pinion=teeth)
        self.node = rclpy.create_node('pump_node', context=context, parameter_overrides=[
            Parameter('teeth_pinion', value=teeth), Parameter('speed', value=157.08)],
            automatically_declare_parameters_from_overrides=True)
        self.pub = self.node.create_publisher(
            Float64MultiArray, '/pressure', QoSProfile(depth=1000,
                                                       reliability=ReliabilityPolicy.RELIABLE))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.sent = 0

    def publish(self, seconds: float) -> None:
        for _ in range(round(seconds * 100)):
            self.pub.publish(self.pump.message_bytes(self.sent))
            self.sent += 1
            time.sleep(0.01)

    def wait_matched(self, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while self.pub.get_subscription_count() < 1:
            assert time.monotonic() < deadline, 'the recorder never subscribed'
            time.sleep(0.02)

    def close(self) -> None:
        from rclpy.duration import Duration
        self.pub.wait_for_all_acked(Duration(seconds=5))
        self.executor.shutdown()
        self.node.destroy_node()


def test_restart_and_parameter_change_store_new_snapshots(tmp_path, rclpy_context,
                                                         launch_node):
    from rclpy.parameter import Parameter
    output = tmp_path / 'run.mcap'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                           "topics:=['/pressure']", '-p', 'discovery_interval:=0.1')
    first = FakePump(rclpy_context, 13)
    try:
        first.wait_matched()
        recorder.wait_for('stored')
        first.publish(0.5)
        first.node.set_parameters([Parameter('speed', value=200.0)])
        recorder.wait_for('speed changed')
        first.publish(0.3)
    finally:
        first.close()
    second = FakePump(rclpy_context, 11)
    try:
        second.wait_matched()
        recorder.wait_for('storing its parameters again')
        second.publish(1.0)
    finally:
        second.close()
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    recording = load_recording([output])
    teeth = [(s.get('teeth_pinion'), s.get('speed')) for _, s in recording.snapshots]
    assert teeth[:2] == [('13', '157.08'), ('13', '200.0')] and teeth[-1] == ('11', '157.08'), \
        recorder.output()
    assert len(recording.pressure) == (first.sent + second.sent) * 200
    parts = teeth_parts(recording)
    assert [(p.teeth_pinion, p.source, p.stop - p.start) for p in parts] == \
        [(13, 'recording', first.sent * 200), (11, 'recording', second.sent * 200)]
