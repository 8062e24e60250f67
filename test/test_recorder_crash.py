"""recorder_node under SIGKILL and on a full disk: what is on disk is readable, everything older
than flush_interval is there, and ``igp-sim recover`` completes the file."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import threading
import time

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from igp_sim.recording.reader import McapFormatError, McapScanner
from igp_sim.recording.synthetic import SyntheticPump

ROS_DOMAIN_ID = 51
RECORDER = 'igp_sim.nodes.recorder_node'
FLUSH_INTERVAL = 1.0


@pytest.fixture()
def publisher(rclpy_context):
    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    node = rclpy.create_node('crash_source', context=rclpy_context)
    pub = node.create_publisher(Float64MultiArray, '/pressure',
                                QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    yield pub
    node.destroy_node()


class Stream(threading.Thread):
    """Publish SyntheticPump messages at ``rate`` Hz, keeping (send time ns, bytes)."""

    def __init__(self, pub, rate: float = 200.0) -> None:
        super().__init__(daemon=True)
        self.pub, self.rate = pub, rate
        self.sent: list[tuple[int, bytes]] = []
        self.halt = threading.Event()

    def run(self) -> None:
        pump, start, i = SyntheticPump(), time.monotonic(), 0
        while not self.halt.is_set():
            data = pump.message_bytes(i)
            self.sent.append((time.time_ns(), data))
            self.pub.publish(data)
            i += 1
            time.sleep(max(0.0, start + i / self.rate - time.monotonic()))


def wait_matched(pub, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, 'recorder never subscribed'
        time.sleep(0.02)


def scan(path) -> tuple[list[bytes], str]:
    got, problem = [], ''
    try:
        for message in McapScanner(path).messages():
            got.append(message.data)
    except McapFormatError as exc:
        problem = str(exc)
    return got, problem


def test_sigkill_loses_at_most_flush_interval_and_recover_completes(tmp_path, publisher,
                                                                     launch_node, ros_env):
    output = tmp_path / 'killed.mcap'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
                           "topics:=['pressure']", '-p', f'flush_interval:={FLUSH_INTERVAL}',
                           '-p', 'chunk_size:=67108864')  # only the flush timer closes chunks
    recorder.wait_for('recording /pressure')
    wait_matched(publisher)
    stream = Stream(publisher)
    stream.start()
    time.sleep(3.5)
    killed_at = time.time_ns()
    recorder.stop(signal.SIGKILL)
    stream.halt.set()
    stream.join()

    got, problem = scan(output)
    assert 'ends without a footer' in problem or 'truncated record' in problem, problem
    sent = [data for _, data in stream.sent]
    assert got == sent[:len(got)]  # a prefix: in order, bit-identical
    old_enough = [data for t, data in stream.sent if t < killed_at - FLUSH_INTERVAL * 1e9]
    assert len(old_enough) > 400 and len(got) >= len(old_enough)

    proc = subprocess.run([sys.executable, '-m', 'igp_sim', 'recover', str(output)],
                          capture_output=True, text=True, env=ros_env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'broke:' in proc.stdout and f'wrote {len(got)} messages' in proc.stdout
    with open(output, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().statistics.message_count == len(got)
        decoded = [d for _, _, _, d in reader.iter_decoded_messages()]
    assert len(decoded) == len(got) and decoded[0].layout.dim[0].size == 200
    from rosbags.rosbag2 import Reader
    with Reader(output) as bag:
        assert [bytes(raw) for _, _, raw in bag.messages()] == got


def test_full_disk_is_a_clear_error_and_the_file_stays_readable(tmp_path, publisher, ros_env):
    limit = 3_000_000
    output = tmp_path / 'full.mcap'
    log = open(tmp_path / 'recorder.log', 'w+')

    def limit_file_size() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.Popen(
        [sys.executable, '-m', RECORDER, '--ros-args', '-p', f'output:={output}', '-p',
         "topics:=['pressure']", '-p', 'chunk_size:=200000'],
        env=ros_env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        start_new_session=True, preexec_fn=limit_file_size)
    stream = Stream(publisher, rate=400.0)
    try:
        wait_matched(publisher, timeout=20)
        stream.start()
        code = proc.wait(timeout=30)  # the recorder stops itself when the disk is full
    finally:
        stream.halt.set()
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    log.seek(0)
    text = log.read()
    assert code == 1, text
    assert f'recording stopped: [Errno 27] writing {output} failed: File too large' in text
    assert output.stat().st_size <= limit
    got, problem = scan(output)
    assert problem == '' or 'ends without a footer' in problem, problem
    sent = [data for _, data in stream.sent]
    assert len(got) > 100 and got == sent[:len(got)]
    assert f'stopped: {len(got)} messages' in text
