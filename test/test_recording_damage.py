"""Damaged recordings written by another writer (the ``mcap`` package's): a flipped byte in a
middle chunk loses that chunk only -- found again through the chunk index, or by scanning when
the summary is gone -- in analyze, export, recover and the reader; a zero-length message is
skipped and reported, not a refusal of the file; ``export --csv`` refuses a symlink."""

from __future__ import annotations

import csv
import json
import os
import struct

import pytest
from mcap.reader import make_reader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, IndexType, Writer

from igp_sim.cli.main import main
from igp_sim.recording import schemas
from igp_sim.recording.reader import McapScanner, iter_messages
from igp_sim.recording.recover import recover
from igp_sim.recording.synthetic import SyntheticPump

ARRAY = 'std_msgs/msg/Float64MultiArray'
MESSAGES = 200
PER_CHUNK = 4
T0 = 1_700_000_000_000_000_000
PERIOD = 10_000_000


def write_mcap(path, messages=MESSAGES, data=None, summary=True):
    """``messages`` pressure messages (SyntheticPump, 200 samples each), PER_CHUNK per zstd
    chunk, written by the mcap package; ``data(i)`` replaces message i's bytes.
    """
    pump = SyntheticPump()
    size = len(pump.message_bytes(0))
    with open(path, 'wb') as f:
        writer = Writer(f, chunk_size=int(size * (PER_CHUNK - 0.5)),
                        compression=CompressionType.ZSTD,
                        index_types=IndexType.ALL if summary else IndexType(0),
                        use_summary_offsets=summary, repeat_channels=summary,
                        repeat_schemas=summary, use_statistics=summary)
        writer.start(profile='ros2', library='mcap-test')
        definition = schemas.message_definition(ARRAY)
        schema = writer.register_schema(ARRAY, SchemaEncoding.ROS2, definition.text.encode())
        channel = writer.register_channel('/pressure', MessageEncoding.CDR, schema)
        for i in range(messages):
            payload = pump.message_bytes(i) if data is None else data(i)
            writer.add_message(channel, T0 + i * PERIOD, payload, T0 + i * PERIOD, i + 1)
        writer.finish()
    return path


def chunk_offsets(path):
    with open(path, 'rb') as f:
        return [c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes]


def flip(path, position, out):
    data = bytearray(path.read_bytes())
    data[position] ^= 0x5A
    out.write_bytes(bytes(data))
    return out


def sequences(path):
    got = []
    for message in iter_messages([path], problems=[]):
        got.append(message.sequence)
    return got


def run(*args, capsys):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope='module')
def intact(tmp_path_factory):
    path = write_mcap(tmp_path_factory.mktemp('damage') / 'ok.mcap')
    chunks = chunk_offsets(path)
    assert len(chunks) == MESSAGES // PER_CHUNK
    return path, chunks


def lost_chunk(chunk: int) -> set[int]:
    return set(range(chunk * PER_CHUNK + 1, (chunk + 1) * PER_CHUNK + 1))


@pytest.mark.parametrize('where', ['data', 'length'])
def test_a_flipped_byte_in_a_middle_chunk_loses_that_chunk_only(intact, tmp_path, where,
                                                                capsys):
    path, chunks = intact
    middle = 25
    # in its compressed records (CRC / zstd fail, the frame holds) or in its length field
    # (the frame is lost: the chunk index says where the next chunk starts)
    position = chunks[middle] + (200 if where == 'data' else 5)
    bad = flip(path, position, tmp_path / 'bad.mcap')
    expected = sorted(set(range(1, MESSAGES + 1)) - lost_chunk(middle))
    assert sequences(bad) == expected
    code, out, err = run('analyze', str(bad), '--json', capsys=capsys)
    assert code == 1 and f'at byte {chunks[middle]}' in err, err
    assert json.loads(out)['samples'] == len(expected) * 200
    csv_path = tmp_path / 'out.csv'
    code, out, err = run('export', str(bad), '--csv', str(csv_path), capsys=capsys)
    assert code == 1 and out.startswith(f'{csv_path}: {len(expected) * 200} rows'), err
    report = recover(bad, tmp_path / 'fixed.mcap')
    assert report.message_count == len(expected) and not report.was_complete
    assert f'at byte {chunks[middle]}' in report.problem
    with open(tmp_path / 'fixed.mcap', 'rb') as f:  # read back by the mcap package
        assert [m.sequence for _, _, m in make_reader(f).iter_messages()] == expected


def test_without_a_summary_the_next_sound_chunk_is_found_by_scanning(tmp_path):
    path = write_mcap(tmp_path / 'plain.mcap', summary=False)
    data = path.read_bytes()
    # the chunk offsets, found independently: each Chunk record after its predecessor
    offsets, pos = [], 8
    while pos < len(data):
        opcode, length = struct.unpack_from('<BQ', data, pos)
        if opcode == 0x06:
            offsets.append(pos)
        if opcode == 0x0F:
            break
        pos += 9 + length
    assert len(offsets) == MESSAGES // PER_CHUNK
    bad = flip(path, offsets[25] + 3, tmp_path / 'bad.mcap')  # its length: the frame is lost
    scanner = McapScanner(bad)
    got = []
    with pytest.raises(ValueError, match=f'at byte {offsets[25]}; skipped .* to the next intact '
                                         f'record at byte {offsets[26]}'):
        for message in scanner.messages():
            got.append(message.sequence)
    assert got == sorted(set(range(1, MESSAGES + 1)) - lost_chunk(25))


def test_a_zero_length_message_is_skipped_and_reported(tmp_path, capsys):
    pump = SyntheticPump()
    path = write_mcap(tmp_path / 'empty.mcap', messages=100,
                      data=lambda i: b'' if i == 50 else pump.message_bytes(i))
    with open(path, 'rb') as f:  # the file itself is sound
        assert len([m for _, _, m in make_reader(f).iter_messages()]) == 100
    code, out, err = run('analyze', str(path), '--json', capsys=capsys)
    assert code == 1, err
    assert json.loads(out)['samples'] == 99 * 200
    assert 'a message on /pressure does not decode' in err and 'skipped it' in err, err
    code, out, err = run('export', str(path), '--csv', str(tmp_path / 'e.csv'), capsys=capsys)
    assert code == 1 and f'{99 * 200} rows' in out, err
    with open(tmp_path / 'e.csv', newline='') as f:
        assert sum(1 for _ in csv.reader(f)) == 99 * 200 + 1


def test_export_refuses_a_symlink_at_the_output(intact, tmp_path, capsys):
    path, _ = intact
    target = tmp_path / 'precious.txt'
    target.write_text('keep me\n')
    link = tmp_path / 'out.csv'
    link.symlink_to(target)
    code, _, err = run('export', str(path), '--csv', str(link), capsys=capsys)
    assert code == 2 and f'{link} is a symlink' in err, err
    assert target.read_text() == 'keep me\n' and link.is_symlink()
    os.mkfifo(tmp_path / 'pipe.csv')
    code, _, err = run('export', str(path), '--csv', str(tmp_path / 'pipe.csv'), capsys=capsys)
    assert code == 2 and 'is a FIFO' in err, err  # refused, never opened (no hang)
