"""Files written by BagWriter, read back by independent readers (no DDS).

Checks what rosbag2's MCAP reader needs (rosbag2_storage_mcap/src/mcap_storage.cpp: a
Statistics record, a schema for every channel, one serialization format, a parseable
``rosbag2`` record), decoding with mcap_ros2 and rosbags, crash prefixes, corruption, splits
and a full disk.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
import textwrap

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from igp_sim.recording import schemas
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.qos import INFINITE_NS, QosProfile, from_yaml
from igp_sim.recording.reader import McapFormatError, McapScanner, recording_files
from igp_sim.recording.recover import recover
from igp_sim.recording.synthetic import VOLUME_LABELS, SyntheticPump

T0 = 1_700_000_000_000_000_000
OFFER = (QosProfile(history='unknown', depth=0, deadline_ns=INFINITE_NS,
                    lifespan_ns=INFINITE_NS, liveliness='automatic',
                    liveliness_lease_duration_ns=INFINITE_NS),)
TOPICS = [('/pressure', 'std_msgs/msg/Float64MultiArray'),
          ('/volume', 'std_msgs/msg/Float64MultiArray'),
          ('/speed', 'std_msgs/msg/Float64'),
          ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray')]


@functools.cache
def diagnostics_bytes(i: int) -> bytes:
    """Serialized by rosbags (zero padding, so the same in every process; rclpy's is not)."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id='')
    status = types['diagnostic_msgs/msg/DiagnosticStatus'](
        level=0, name='pump_node', message=f'ok {i}', hardware_id='',
        values=[types['diagnostic_msgs/msg/KeyValue'](key='i', value=str(i))])
    msg = types['diagnostic_msgs/msg/DiagnosticArray'](header=header, status=[status])
    return bytes(store.serialize_cdr(msg, 'diagnostic_msgs/msg/DiagnosticArray'))


def expected_messages(n: int) -> list[tuple[str, int, bytes]]:
    """(topic, log time, bytes) of the stream ``write_stream`` writes, in order."""
    pump = SyntheticPump()
    out = []
    for i in range(n):
        log = T0 + i * pump.message_period_ns()
        out.append(('/pressure', log, pump.message_bytes(i)))
        out.append(('/volume', log + 1, pump.message_bytes(i, VOLUME_LABELS)))
        if i % 10 == 0:
            out.append(('/speed', log + 2, pump.speed_bytes()))
            out.append(('/diagnostics', log + 3, diagnostics_bytes(i)))
    return out


def write_stream(output: str, n: int = 60, flush_every: int = 0, **kwargs) -> BagWriter:
    bag = BagWriter(OutputLayout.resolve(output), **kwargs)
    handles = {topic: bag.add_topic(TopicMetadata(topic, type_name, 'cdr', OFFER,
                                                  schemas.type_hash(type_name)))
               for topic, type_name in TOPICS}
    for j, (topic, log, data) in enumerate(expected_messages(n)):
        bag.write(handles[topic], data, log, log - 1000, sequence=j + 1)
        if flush_every and j % flush_every == flush_every - 1:
            bag.flush(wait=True)
    return bag


def read_all(path) -> list[tuple[str, int, bytes]]:
    return [(m.topic, m.log_time, m.data) for m in McapScanner(path).messages()]


@pytest.fixture()
def recording(tmp_path):
    bag = write_stream(str(tmp_path / 'run.mcap'))
    (path,) = bag.close()
    return path


def test_file_meets_what_rosbag2s_mcap_reader_requires(recording):
    with open(recording, 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert header.profile == 'ros2'
    stats = summary.statistics
    assert stats is not None and stats.message_count == len(expected_messages(60))
    assert stats.channel_count == len(TOPICS) and stats.chunk_count == len(summary.chunk_indexes)
    assert {c.message_encoding for c in summary.channels.values()} == {'cdr'}
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]  # a schema for every channel
        type_name = dict(TOPICS)[channel.topic]
        assert (schema.name, schema.encoding) == (type_name, 'ros2msg')
        assert schema.data.decode() == schemas.message_definition(type_name).text
        assert from_yaml(channel.metadata['offered_qos_profiles']) == list(OFFER)
        assert channel.metadata['topic_type_hash'] == schemas.type_hash(type_name)
    # rosbag2 reads every 'rosbag2' record through the metadata index; the last one counts.
    assert [i.name for i in summary.metadata_indexes].count('rosbag2') == 2
    bag = yaml.safe_load(metadata['rosbag2']['serialized_metadata'])
    assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
    assert bag['message_count'] == stats.message_count
    assert bag['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
    assert bag['duration']['nanoseconds'] == stats.message_end_time - stats.message_start_time
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in bag['topics_with_message_count']}
    assert counts == {summary.channels[c].topic: n
                      for c, n in stats.channel_message_counts.items()}
    topic = bag['topics_with_message_count'][0]['topic_metadata']
    assert topic['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['type_description_hash'].startswith('RIHS01_')


def test_messages_decode_with_mcap_ros2_bit_identical_in_order(recording):
    expected = expected_messages(60)
    with open(recording, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = [(c.topic, m.log_time, m.data, d)
               for _, c, m, d in reader.iter_decoded_messages(log_time_order=False)]
    assert [(t, lt, d) for t, lt, d, _ in got] == expected
    pressure = [d for t, _, _, d in got if t == '/pressure']
    assert pressure[0].layout.dim[1].label == 't,angle,p1,p2'
    assert len(pressure[0].data) == 800
    diag = [d for t, _, _, d in got if t == '/diagnostics']
    assert diag[-1].status[0].message == 'ok 50'


def test_messages_decode_with_rosbags(recording):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    expected = expected_messages(60)
    with Reader(recording) as reader:
        assert reader.message_count == len(expected)
        store = get_typestore(Stores.EMPTY)
        for connection in reader.connections:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        speed = [store.deserialize_cdr(raw, c.msgtype) for c, _, raw in reader.messages()
                 if c.topic == '/speed']
    assert sorted(got, key=lambda m: m[1]) == expected
    assert speed[0].data == SyntheticPump().speed


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_every_compression_reads_back(tmp_path, compression):
    bag = write_stream(str(tmp_path / f'{compression}.mcap'), n=30, compression=compression,
                       chunk_size=20_000)
    (path,) = bag.close()
    with open(path, 'rb') as f:
        summary = make_reader(f).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {
        {'none': ''}.get(compression, compression)}
    assert read_all(path) == expected_messages(30)


def test_unfinished_file_is_readable_up_to_the_last_flush_and_recovers(tmp_path):
    bag = write_stream(str(tmp_path / 'live.mcap'), n=60, flush_every=25,
                       chunk_size=10_000_000)  # only flushes close chunks
    flushed_size = bag.size  # what a SIGKILL now would leave on disk
    flushed = bag.messages_written
    live = bag.path
    torn = bag.chunk_offsets[-1] + 40  # inside the last chunk
    for cut, name in ((flushed_size, 'killed.mcap'), (torn, 'torn.mcap')):
        crash = tmp_path / name
        with open(live, 'rb') as src, open(crash, 'wb') as dst:
            dst.write(src.read(cut))
        scanner = McapScanner(crash)
        got = []
        with pytest.raises(McapFormatError) as err:
            for message in scanner.messages():
                got.append((message.topic, message.log_time, message.data))
        assert str(crash) in str(err.value) and 'at byte' in str(err.value)
        if cut == flushed_size:
            assert 'ends without a footer' in str(err.value)
            assert got == expected_messages(60)[:flushed]
        else:
            assert 'truncated record' in str(err.value)
            assert got == expected_messages(60)[:len(got)] and len(got) < flushed
        report = recover(crash)
        assert not report.was_complete and report.message_count == len(got)
        assert McapScanner(crash).messages and read_all(crash) == got
        with open(crash, 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            summary = reader.get_summary()
            assert summary.statistics.message_count == len(got)
            assert {c.topic for c in summary.channels.values()} == {t for t, _ in TOPICS}
            assert sum(1 for _ in reader.iter_decoded_messages()) == len(got)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert yaml.safe_load(meta['rosbag2']['serialized_metadata'])['message_count'] == len(got)
    bag.close()
    assert recover(live).was_complete  # a finished file is left alone


def test_corrupt_chunk_is_reported_with_its_offset(recording, tmp_path):
    with open(recording, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 2
    bad = tmp_path / 'bad.mcap'
    data = bytearray(recording.read_bytes())
    second = chunks[1]
    data[second.chunk_start_offset + second.chunk_length - 50] ^= 0xFF
    bad.write_bytes(bytes(data))
    got = []
    with pytest.raises(McapFormatError) as err:
        for message in McapScanner(bad).messages():
            got.append(message)
    assert err.value.offset == second.chunk_start_offset
    assert f'{bad}: corrupt chunk' in str(err.value)
    with open(recording, 'rb') as f:
        first_chunk = sum(1 for m in make_reader(f).iter_messages()
                          if m[2].log_time <= chunks[0].message_end_time)
    assert len(got) == first_chunk


def test_not_mcap_and_missing_files_are_named(tmp_path):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'hello world, not mcap')
    with pytest.raises(McapFormatError, match='junk.mcap: not an MCAP file'):
        list(McapScanner(junk).messages())
    with pytest.raises(FileNotFoundError, match='nothing.mcap'):
        recording_files([tmp_path / 'nothing.mcap'])


@pytest.mark.parametrize('mode', ['size', 'duration'])
def test_splits_lose_nothing_at_the_seams(tmp_path, mode):
    kwargs = ({'split_size': 60_000} if mode == 'size' else
              {'split_duration': 100_000_000})  # 0.1 s of log time
    bag = write_stream(str(tmp_path / 'bag'), n=100, chunk_size=16_000, **kwargs)
    paths = bag.close()
    assert len(paths) >= 3
    assert [p.name for p in paths] == [f'bag_{i}.mcap' for i in range(len(paths))]
    got = []
    for path in paths:
        with open(path, 'rb') as f:
            summary = make_reader(f).get_summary()
        assert summary.statistics.message_count > 0
        assert {c.topic for c in summary.channels.values()} == {t for t, _ in TOPICS}
        if mode == 'duration':
            span = summary.statistics.message_end_time - summary.statistics.message_start_time
            assert span < 100_000_000
        got.extend(read_all(path))
    assert got == expected_messages(100)
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['relative_file_paths'] == [p.name for p in paths]
    assert info['message_count'] == len(got) == sum(f['message_count'] for f in info['files'])
    assert recording_files([tmp_path / 'bag']) == paths
    from rosbags.rosbag2 import Reader
    with Reader(tmp_path / 'bag') as reader:  # rosbags reads the bag folder too
        assert [(c.topic, t) for c, t, _ in reader.messages()] == [(t, lt) for t, lt, _ in got]


def test_file_mode_split_names_and_no_overwrite(tmp_path):
    bag = write_stream(str(tmp_path / 'run.mcap'), n=40, chunk_size=8_000, split_size=20_000)
    paths = bag.close()
    assert paths[0].name == 'run_0.mcap' and len(paths) > 1
    assert recording_files(list(reversed(paths))) == paths
    with pytest.raises(FileExistsError, match='run_0.mcap exists'):
        write_stream(str(tmp_path / 'run.mcap'), n=1, split_size=20_000)
    with pytest.raises(ValueError, match='split_size 10 B is below the minimum'):
        BagWriter(OutputLayout.resolve(str(tmp_path / 'x.mcap')), split_size=10)


def test_output_that_cannot_be_created_is_a_clear_error(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    with pytest.raises(OSError, match='file'):
        write_stream(str(blocker / 'sub' / 'run.mcap'), n=1)


FULL_DISK = textwrap.dedent('''
    import resource, signal, sys
    sys.path.insert(0, {repo!r})
    sys.path.insert(0, {test_dir!r})
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
    from test_recording_writer import write_stream
    from igp_sim.recording.writer import McapWriteError
    try:
        bag = write_stream({output!r}, n=400, flush_every=40, chunk_size=30_000)
        bag.close()
    except McapWriteError as exc:
        print('ERROR', exc)
        try:
            bag.close()
        except Exception:
            pass
        sys.exit(3)
''')


def test_full_disk_gives_a_clear_error_and_leaves_a_readable_file(tmp_path):
    limit = 150_000
    output = tmp_path / 'full.mcap'
    script = FULL_DISK.format(repo=str(os.path.dirname(os.path.dirname(__file__))),
                              test_dir=os.path.dirname(__file__), limit=limit,
                              output=str(output))
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert f'writing {output} failed: File too large' in proc.stdout
    assert output.stat().st_size <= limit
    got = []
    scanner = McapScanner(output)
    try:
        for message in scanner.messages():
            got.append((message.topic, message.log_time, message.data))
    except McapFormatError as exc:
        # No room for the summary either: the file must still end on a record boundary.
        assert 'ends without a footer' in str(exc), exc
    assert len(got) > 20 and got == expected_messages(400)[:len(got)]
    if scanner.complete:
        with open(output, 'rb') as f:
            assert make_reader(f).get_summary().statistics.message_count == len(got)
    else:
        report = recover(output, tmp_path / 'recovered.mcap')
        assert report.message_count == len(got)
        assert read_all(tmp_path / 'recovered.mcap') == got


def test_full_disk_without_room_for_the_summary_stays_a_valid_prefix(tmp_path):
    output = tmp_path / 'prefix.mcap'
    bag = write_stream(str(output), n=20, flush_every=10)
    size, on_disk = bag.size, bag.messages_written
    # Simulate a full disk: from now on every write fails.
    real_writev = os.writev

    def no_space(fd, parts):
        raise OSError(28, 'No space left on device')

    os.writev = no_space
    try:
        with pytest.raises(OSError, match='No space left on device'):
            bag.close()
    finally:
        os.writev = real_writev
    assert output.stat().st_size == size
    with pytest.raises(McapFormatError, match='ends without a footer'):
        list(McapScanner(output).messages())
    shutil.copy(output, tmp_path / 'copy.mcap')
    assert recover(tmp_path / 'copy.mcap').message_count == on_disk == bag.messages_written
    assert bag.unfinished == [output]


def test_indexes_point_at_the_messages_and_crcs_hold(recording):
    """What indexed readers (Foxglove, the C++ reader rosbag2 uses) rely on."""
    import struct
    import zlib

    import zstandard

    data = recording.read_bytes()
    with open(recording, 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count
    # Footer: summary CRC covers the summary section and the footer's first fields.
    assert data[-8:] == b'\x89MCAP0\r\n' and data[:8] == b'\x89MCAP0\r\n'
    footer = data[-8 - 29:-8]
    opcode, length, summary_start, offset_start, crc = struct.unpack('<BQQQI', footer)
    assert (opcode, length) == (0x02, 20)
    assert zlib.crc32(data[summary_start:-8 - 4]) == crc
    assert data[summary_start - 13] == 0x0F  # DataEnd right before the summary
    total = 0
    for chunk in summary.chunk_indexes:
        assert data[chunk.chunk_start_offset] == 0x06
        body = data[chunk.chunk_start_offset + 9:chunk.chunk_start_offset + chunk.chunk_length]
        start, end, size, chunk_crc = struct.unpack_from('<QQQI', body)
        assert (start, end) == (chunk.message_start_time, chunk.message_end_time)
        records = zstandard.ZstdDecompressor().decompress(body[-chunk.compressed_size:],
                                                          max_output_size=size)
        assert zlib.crc32(records) == chunk_crc and len(records) == chunk.uncompressed_size
        index_end = chunk.chunk_start_offset + chunk.chunk_length + chunk.message_index_length
        for channel_id, offset in chunk.message_index_offsets.items():
            assert offset < index_end and data[offset] == 0x07
            (cid, nbytes) = struct.unpack_from('<HI', data, offset + 9)
            assert cid == channel_id
            entries = struct.unpack_from(f'<{nbytes // 8}Q', data, offset + 15)
            for log_time, position in zip(entries[::2], entries[1::2]):
                assert records[position] == 0x05
                message_channel, _, message_time = struct.unpack_from('<HIQ', records,
                                                                      position + 9)
                assert (message_channel, message_time) == (channel_id, log_time)
                assert start <= log_time <= end
                total += 1
    assert total == summary.statistics.message_count
    for index in summary.metadata_indexes:
        assert data[index.offset] == 0x0C
        assert struct.unpack_from('<Q', data, index.offset + 1)[0] + 9 == index.length


def test_chunk_table_is_compact_and_the_summary_lists_every_chunk(tmp_path):
    """The per-chunk table is what grows with a recording (the summary needs every chunk):
    a few hundred bytes per chunk, not an object graph of about 1 KB (the recorder's RSS grew
    13 MB/h at 2-4 chunks/s)."""
    import tracemalloc

    from igp_sim.recording.writer import McapWriter

    writer = McapWriter(tmp_path / 'many.mcap', compression='')
    schema = writer.add_schema('std_msgs/msg/Float64', 'ros2msg', b'float64 data')
    channels = [writer.add_channel(f'/t{i}', 'cdr', schema) for i in range(4)]
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    n = 2000
    for k in range(n):
        for c in channels:
            writer.add_message(c, T0 + k * 1000 + c, T0, b'\0\1\0\0' + bytes(8), sequence=k)
        writer.flush()
    writer.sync(wait=True)
    per_chunk = (tracemalloc.get_traced_memory()[0] - before) / n
    tracemalloc.stop()
    writer.close()
    assert per_chunk < 300, per_chunk
    with open(tmp_path / 'many.mcap', 'rb') as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) == n and summary.statistics.chunk_count == n
        assert summary.statistics.channel_message_counts == dict.fromkeys(channels, n)
        assert summary.statistics.message_end_time == T0 + (n - 1) * 1000 + channels[-1]
        assert sum(1 for _ in reader.iter_messages()) == 4 * n
