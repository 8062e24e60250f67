"""Recordings open with Foxglove's own decoders, under Node.js.

``test/js/decode_mcap.mjs`` reads each file with ``@mcap/core`` (``McapIndexedReader``, chunk
CRCs checked), parses every channel's schema with ``@foxglove/rosmsg`` (``ros2: true``, what
the Foxglove app uses) and decodes every message with ``@foxglove/rosmsg2-serialization``. The
files: a live recorder_node recording over DDS split into several files, a recovered crash
prefix of one of them, and BagWriter files in each compression. Every channel and every
message must decode, consume its bytes (up to CDR's end padding) and equal what mcap_ros2
decodes. The npm packages are pinned by ``test/js/package-lock.json`` and installed with
``npm ci`` into ``test/js/node_modules`` (git-ignored); without ``node``/``npm`` the module
is skipped.
"""

from __future__ import annotations

import json
import math
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from test_recording_writer import TOPICS, expected_messages, write_stream

from igp_sim.recording import schemas
from igp_sim.recording.recover import recover
from igp_sim.recording.synthetic import SyntheticPump

ROS_DOMAIN_ID = 52
RECORDER = 'igp_sim.nodes.recorder_node'
JS = Path(__file__).resolve().parent / 'js'


@pytest.fixture(scope='module')
def foxglove():
    """``decode(paths)`` -> {path: {channels: {topic: {...}}}} from decode_mcap.mjs."""
    node, npm = shutil.which('node'), shutil.which('npm')
    if node is None or npm is None:
        pytest.skip('Foxglove decoder check needs node and npm on PATH (not found)')
    installed = JS / 'node_modules' / '.package-lock.json'
    if not installed.exists() or \
            installed.stat().st_mtime < (JS / 'package-lock.json').stat().st_mtime:
        done = subprocess.run([npm, 'ci', '--no-audit', '--no-fund', '--ignore-scripts'],
                              cwd=JS, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f'npm ci in {JS} failed:\n{done.stdout}\n{done.stderr}'

    def decode(paths: list[Path]) -> dict[str, dict]:
        done = subprocess.run([node, 'decode_mcap.mjs', *map(str, paths)], cwd=JS,
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, f'Foxglove decoders failed: {done.stderr}'
        return json.loads(done.stdout)['files']
    return decode


def plain(value):
    """A message decoded by mcap_ros2 in the JSON form decode_mcap.mjs prints."""
    if isinstance(value, float) and not math.isfinite(value):
        return 'NaN' if math.isnan(value) else ('Infinity' if value > 0 else '-Infinity')
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, '__slots__'):
        return {name: plain(getattr(value, name)) for name in value.__slots__}
    return value


def mcap_ros2_messages(path: Path) -> dict[str, list]:
    out: dict[str, list] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append(plain(decoded))
    return out


def assert_same_as_mcap_ros2(decoded: dict[str, dict], paths: list[Path]) -> None:
    """Every channel of every file decoded by Foxglove, every message equal to mcap_ros2's."""
    for path in paths:
        channels = decoded[str(path)]['channels']
        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        assert set(channels) == {c.topic for c in summary.channels.values()}
        reference = mcap_ros2_messages(path)
        for topic, got in channels.items():
            assert got['schemaEncoding'] == 'ros2msg' and got['messageEncoding'] == 'cdr'
            assert 0 <= got['maxUnreadBytes'] <= 3, (path, topic)  # CDR end padding only
            assert got['count'] == len(reference.get(topic, [])), (path, topic)
            assert got['messages'] == reference.get(topic, []), (path, topic)


def test_every_installed_message_type_parses_in_foxglove(foxglove, tmp_path):
    """Every .msg type installed here (the recorder records any of them) gets a schema that
    @foxglove/rosmsg parses and rosmsg2-serialization builds a reader from."""
    share = schemas.share_directory('std_msgs').parent
    texts = {}
    for msg in sorted(share.glob('*/msg/*.msg')):
        name = f'{msg.parent.parent.name}/msg/{msg.stem}'
        definition = schemas.message_definition(name)
        if definition.encoding == 'ros2msg':
            texts[name] = definition.text
    assert len(texts) > 100 and 'diagnostic_msgs/msg/DiagnosticArray' in texts
    (tmp_path / 'schemas.json').write_text(json.dumps(texts))
    done = subprocess.run([shutil.which('node'), 'decode_mcap.mjs', '--schemas',
                           str(tmp_path / 'schemas.json')], cwd=JS, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    failures = {k: v for k, v in json.loads(done.stdout).items() if v != 'ok'}
    # A type of constants only (rcl_interfaces/ParameterType) has no fields to decode, which
    # rosmsg2-serialization refuses for any schema text, rosbag2's too.
    no_fields = {k for k in failures if not _fields(texts[k].split(f'\n{"=" * 80}\n')[0])}
    assert {k: v for k, v in failures.items() if k not in no_fields} == {}
    assert set(failures.values()) <= {'MessageReader initialized with no root MessageDefinition'}


def _fields(text: str) -> list[str]:
    """The field lines of a .msg text (not comments, blank lines or constants)."""
    lines = (line.split('#', 1)[0].strip() for line in text.splitlines())
    return [line for line in lines if line and '=' not in line.split()[-1] and
            '=' not in line]


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_bagwriter_files_decode_in_foxglove(foxglove, tmp_path, compression):
    (path,) = write_stream(str(tmp_path / 'run.mcap'), n=30, compression=compression,
                           chunk_size=20_000).close()
    decoded = foxglove([path])
    channels = decoded[str(path)]['channels']
    counts = {topic: sum(1 for t, _, _ in expected_messages(30) if t == topic)
              for topic, _ in TOPICS}
    assert {t: c['count'] for t, c in channels.items()} == counts
    status = channels['/diagnostics']['messages'][2]['status'][0]
    assert (status['name'], status['message'], status['values']) == (
        'pump_node', 'ok 20', [{'key': 'i', 'value': '20'}])
    assert_same_as_mcap_ros2(decoded, [path])


def test_live_split_and_recovered_recordings_decode_in_foxglove(tmp_path, rclpy_context,
                                                                launch_node, foxglove):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from std_msgs.msg import Float64, Float64MultiArray

    pump = SyntheticPump()
    node = rclpy.create_node('foxglove_source', context=rclpy_context)
    qos = QoSProfile(depth=1000)
    pubs = {'/pressure': node.create_publisher(Float64MultiArray, '/pressure', qos),
            '/speed': node.create_publisher(Float64, '/speed', qos),
            '/diagnostics': node.create_publisher(DiagnosticArray, '/diagnostics', qos)}
    folder = tmp_path / 'bag'
    recorder = launch_node(RECORDER, '--ros-args', '-p', f'output:={folder}', '-p',
                           "topics:=['pressure', 'speed', '/diagnostics']", '-p',
                           'split_size:=40000', '-p', 'chunk_size:=8192')
    try:
        for topic in pubs:
            recorder.wait_for(f'recording {topic}')
        deadline = time.monotonic() + 10
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            assert time.monotonic() < deadline, 'recorder never matched'
            time.sleep(0.02)
        for i in range(60):
            pubs['/pressure'].publish(pump.message_bytes(i))
            if i % 10 == 0:
                pubs['/speed'].publish(Float64(data=10.0 + i))
                msg = DiagnosticArray(status=[DiagnosticStatus(
                    level=DiagnosticStatus.WARN, name='pump_node: stream', message=f'm {i}',
                    hardware_id='igp_sim', values=[KeyValue(key='i', value=str(i))])])
                msg.header.stamp.sec = i
                pubs['/diagnostics'].publish(msg)
            time.sleep(0.002)
        for pub in pubs.values():
            pub.wait_for_all_acked(Duration(seconds=5))
        assert recorder.stop(signal.SIGINT) == 0, recorder.output()
    finally:
        node.destroy_node()
    parts = sorted(folder.glob('bag_*.mcap'), key=lambda p: int(p.stem.split('_')[1]))
    assert len(parts) >= 3
    # a crash prefix of the second part (cut inside its last chunk), recovered
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(parts[1].read_bytes()[: parts[1].stat().st_size * 2 // 3])
    recovered = tmp_path / 'recovered.mcap'
    report = recover(cut, recovered)
    assert not report.was_complete and report.message_count > 0

    decoded = foxglove([*parts, recovered])
    assert_same_as_mcap_ros2(decoded, [*parts, recovered])
    total = {topic: sum(decoded[str(p)]['channels'].get(topic, {}).get('count', 0)
                        for p in parts) for topic in pubs}
    assert total == {'/pressure': 60, '/speed': 6, '/diagnostics': 6}
    diagnostics = [m for p in parts
                   for m in decoded[str(p)]['channels'].get('/diagnostics', {}).get('messages',
                                                                                    [])]
    assert [m['header']['stamp']['sec'] for m in diagnostics] == list(range(0, 60, 10))
    assert diagnostics[3]['status'][0] == {
        'level': 1, 'name': 'pump_node: stream', 'message': 'm 30', 'hardware_id': 'igp_sim',
        'values': [{'key': 'i', 'value': '30'}]}
    pressure = [m for p in parts for m in decoded[str(p)]['channels']['/pressure']['messages']]
    assert pressure[0]['layout']['dim'][1]['label'] == 't,angle,p1,p2'
