"""recorder_node over real DDS: what is published comes back from the file bit-identical, in
order, with the publishers' QoS and type hashes; SIGINT/SIGTERM lose nothing received; late
topics; node-level split seams; bad parameters."""

from __future__ import annotations

import signal
import time

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from igp_sim.recording import schemas
from igp_sim.recording.qos import from_yaml
from igp_sim.recording.reader import McapScanner
from igp_sim.recording.synthetic import SyntheticPump

ROS_DOMAIN_ID = 50
RECORDER = 'igp_sim.nodes.recorder_node'


class Source:
    """An in-test node publishing pre-serialized messages (so we know every byte)."""

    def __init__(self, context, name: str = 'source') -> None:
        import rclpy
        self.node = rclpy.create_node(name, context=context)
        self.pubs: dict[str, object] = {}
        self.sent: dict[str, list[bytes]] = {}

    def publisher(self, topic: str, msg_type, reliability: str = 'reliable',
                  durability: str = 'volatile', depth: int = 1000):
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(depth=depth,
                         reliability=getattr(ReliabilityPolicy, reliability.upper()),
                         durability=getattr(DurabilityPolicy, durability.upper()))
        self.pubs[topic] = self.node.create_publisher(msg_type, topic, qos)
        self.sent[topic] = []
        return self.pubs[topic]

    def publish(self, topic: str, data: bytes) -> None:
        self.pubs[topic].publish(data)
        self.sent[topic].append(data)

    def wait_matched(self, topic: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while self.pubs[topic].get_subscription_count() < 1:
            assert time.monotonic() < deadline, f'recorder never subscribed to {topic}'
            time.sleep(0.02)

    def wait_acked(self) -> None:
        from rclpy.duration import Duration
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=5))

    def close(self) -> None:
        self.node.destroy_node()


@pytest.fixture()
def source(rclpy_context):
    s = Source(rclpy_context)
    yield s
    s.close()


def by_topic(paths) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for path in paths:
        for message in McapScanner(path).messages():
            out.setdefault(message.topic, []).append(message.data)
    return out


def test_sigint_finishes_the_file_with_everything_received(tmp_path, source, launch_node):
    from std_msgs.msg import Float64, Float64MultiArray

    pump = SyntheticPump()
    source.publisher('/latched', Float64, durability='transient_local')
    source.publish('/latched', pump.speed_bytes())  # before the recorder exists
    source.publisher('/pump/pressure', Float64MultiArray)
    output = tmp_path / 'run.mcap'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                           "topics:=['pressure', 'speed', '/latched', 'late']",
                           '-r', '__ns:=/pump')
    recorder.wait_for('recording /pump/pressure')
    recorder.wait_for('recording /latched')
    source.wait_matched('/pump/pressure')
    for i in range(300):
        source.publish('/pump/pressure', pump.message_bytes(i))
        if i % 3 == 0:
            time.sleep(0.001)
    # A topic that appears while recording, offered best effort.
    source.publisher('/pump/late', Float64, reliability='best_effort')
    recorder.wait_for('recording /pump/late')
    source.wait_matched('/pump/late')
    time.sleep(0.2)
    for _ in range(20):
        source.publish('/pump/late', pump.speed_bytes())
        time.sleep(0.005)
    source.wait_acked()  # every reliable message is now received by the recorder
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()

    got = by_topic([output])
    assert got['/pump/pressure'] == source.sent['/pump/pressure']  # bit-identical, in order
    assert got['/latched'] == source.sent['/latched']
    assert len(got['/pump/late']) >= 15  # best effort: nearly all on loopback
    assert set(got['/pump/late']) == {pump.speed_bytes()}
    assert f'stopped: {sum(len(v) for v in got.values())} messages' in recorder.output()

    with open(output, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        decoded = [d for _, c, _, d in reader.iter_decoded_messages()
                   if c.topic == '/pump/pressure']
    assert summary.statistics.message_count == sum(len(v) for v in got.values())
    assert decoded[7].layout.dim[1].label == 't,angle,p1,p2'
    infos = source.node.get_publishers_info_by_topic('/pump/pressure')
    assert channels['/pump/pressure'].metadata['topic_type_hash'] == str(infos[0].topic_type_hash)
    for topic, type_name in (('/pump/pressure', 'std_msgs/msg/Float64MultiArray'),
                             ('/latched', 'std_msgs/msg/Float64')):
        schema = summary.schemas[channels[topic].schema_id]
        assert schema.data.decode() == schemas.message_definition(type_name).text
    offered = {t: from_yaml(c.metadata['offered_qos_profiles'])[0] for t, c in channels.items()}
    assert offered['/latched'].durability == 'transient_local'
    assert offered['/pump/late'].reliability == 'best_effort'
    assert offered['/pump/pressure'].reliability == 'reliable'
    assert '/pump/speed' not in channels  # never published: no channel


def test_sigterm_with_a_backlog_and_splits_loses_nothing(tmp_path, source, launch_node):
    from rosbags.rosbag2 import Reader
    from std_msgs.msg import Float64MultiArray

    pump = SyntheticPump()
    source.publisher('/pressure', Float64MultiArray, depth=5000)
    folder = tmp_path / 'bag'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={folder}', '-p',
                           "topics:=['pressure']", '-p', 'split_size:=300000', '-p',
                           'chunk_size:=65536', '-p', 'queue_depth:=5000')
    recorder.wait_for('recording /pressure')
    source.wait_matched('/pressure')
    for i in range(1500):  # as fast as we can: the recorder has a backlog at the end
        source.publish('/pressure', pump.message_bytes(i))
    source.wait_acked()
    assert recorder.stop(signal.SIGTERM) == 0, recorder.output()

    parts = sorted(folder.glob('bag_*.mcap'), key=lambda p: int(p.stem.split('_')[1]))
    assert len(parts) >= 3
    assert by_topic(parts)['/pressure'] == source.sent['/pressure']
    with Reader(folder) as reader:  # the bag folder, via its metadata.yaml
        assert reader.message_count == 1500
        assert [bytes(raw) for _, _, raw in reader.messages()] == source.sent['/pressure']


#: A publisher that lives like ``ros2 topic pub --once`` (jazzy): wait for matching
#: subscriptions (here as many as given per topic, at most 5 s), publish one message, stay 0.1 s.
ONCE = """
import sys, time
import rclpy
from std_msgs.msg import Float64
rclpy.init()
node = rclpy.create_node('once')
pubs = {}
for arg in sys.argv[1:]:
    topic, wanted = arg.split('=')
    pubs[topic] = (node.create_publisher(Float64, topic, 10), int(wanted))
start = time.monotonic()
while any(p.get_subscription_count() < n for p, n in pubs.values()) and \\
        time.monotonic() < start + 5.0:
    time.sleep(0.01)
for i, (pub, _) in enumerate(pubs.values()):
    pub.publish(Float64(data=41.5 + i))
time.sleep(0.1)
print(f'lived {time.monotonic() - start:.3f} s', flush=True)
node.destroy_node()
rclpy.shutdown()
"""


@pytest.mark.parametrize('how', ['given', 'learned'])
def test_short_lived_publishers_are_recorded(tmp_path, rclpy_context, launch_node, ros_env,
                                             how):
    """A topic whose type is given (``NAME:pkg/msg/Type``) or announced by a subscriber (the
    pump subscribes its inputs) is subscribed before any publisher exists, so a publisher that
    comes and goes between discovery polls is recorded. Given: the recorder polls only at its
    start and then every 60 s, and the publisher waits for one match (ros2 topic pub --once).
    Learned: a stand-in pump subscribes first; the publisher waits for it and the recorder."""
    import subprocess
    import sys

    import rclpy
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64

    pump = rclpy.create_node('pump_stand_in', context=rclpy_context)
    pump.create_subscription(Float64, '/inlet_pressure', lambda _: None, QoSProfile(depth=10))
    output = tmp_path / 'once.mcap'
    topic, entry, interval, wanted = {
        'given': ('/speed', 'speed:std_msgs/msg/Float64', '60.0', 1),
        'learned': ('/inlet_pressure', 'inlet_pressure', '0.2', 2)}[how]
    try:
        recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                               f"topics:=['{entry}']", '-p', f'discovery_interval:={interval}')
        recorder.wait_for(f'recording {topic} [std_msgs/msg/Float64] (reliable, volatile, '
                          'subscribed before any publisher exists)')
        done = subprocess.run([sys.executable, '-c', ONCE, f'{topic}={wanted}'],
                              env=ros_env, capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr
        assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    finally:
        pump.destroy_node()
    with open(output, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(c.topic, d.data) for _, c, _, d in reader.iter_decoded_messages()]
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
    assert got == [(topic, 41.5)], (done.stdout, recorder.output())
    # the channel carries the short-lived publisher's QoS, looked up at its first message
    offered = from_yaml(channels[topic].metadata['offered_qos_profiles'])
    assert [(q.reliability, q.durability) for q in offered] == [('reliable', 'volatile')]
    assert 'publisher(s))' not in recorder.output()  # never discovered by a poll


def test_early_subscription_records_a_latched_message_once(tmp_path, rclpy_context,
                                                           launch_node):
    """Subscribed before any publisher (type from a subscriber), reliable and volatile; a
    transient-local publisher publishes before it has matched. FastDDS hands the latched
    sample to the early subscription (then it is kept), or else the subscription is replaced
    by a transient-local one that gets it: either way the message is in the file once, with
    the publisher's QoS."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64

    other = rclpy.create_node('latched_listener', context=rclpy_context)
    other.create_subscription(Float64, '/config', lambda _: None, QoSProfile(depth=10))
    output = tmp_path / 'latched.mcap'
    try:
        recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                               "topics:=['config']")
        recorder.wait_for('recording /config [std_msgs/msg/Float64] (reliable, volatile, '
                          'subscribed before any publisher exists)')
        pub = other.create_publisher(Float64, '/config', QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        pub.publish(Float64(data=7.25))  # before any match
        recorder.wait_for('publisher(s)', timeout=20)
        time.sleep(0.5)
        assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    finally:
        other.destroy_node()
    with open(output, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(c.topic, d.data) for _, c, _, d in reader.iter_decoded_messages()]
        channels = {c.topic: c for c in reader.get_summary().channels.values()}
    assert got == [('/config', 7.25)], recorder.output()
    offered = from_yaml(channels['/config'].metadata['offered_qos_profiles'])
    assert [q.durability for q in offered] == ['transient_local']


@pytest.mark.parametrize(('args', 'message'), [
    (['-p', 'compression:=gzip'], "compression: 'gzip'; allowed: zstd, lz4, none"),
    (['-p', 'split_size:=10'], 'split_size: 10 B; 0 (off) or >= 1024 B'),
    (['-p', 'flush_interval:=0.0'], 'flush_interval'),
    (['-p', 'output:=/proc/no/such/run.mcap'], '/proc/no/such'),
    (['-p', 'topics:=[]'], 'topics: [] (an empty list); name at least one topic'),
    (['-p', "topics:=['speed:Float64']"], "'Float64' is not a message type"),
])
def test_bad_parameters_exit_2_with_a_clear_error(args, message, launch_node):
    node = launch_node(RECORDER, '--ros-args', *args, ready=None)
    assert node.proc.wait(30) == 2
    assert 'recorder_node: error:' in node.output() and message in node.output(), node.output()


def test_a_type_name_is_resolved_only_among_installed_interfaces(tmp_path, launch_node):
    """A type name (here from ``topics``; on the graph, whatever a participant announced)
    whose package is no installed interface package is refused without importing it:
    ``this/msg/Zen`` used to import Python's ``this`` module, which prints the Zen of Python."""
    output = tmp_path / 'zen.mcap'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                           "topics:=['zen:this/msg/Zen', 'speed']")
    recorder.wait_for('cannot record /zen: type this/msg/Zen is not installed')
    assert 'Beautiful is better than ugly' not in recorder.output()
    assert recorder.proc.poll() is None  # the other topic is still recorded
    assert recorder.stop(signal.SIGINT) == 0, recorder.output()
