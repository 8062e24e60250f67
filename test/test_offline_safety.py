"""File safety of the offline tools: ``recover`` outputs, corrupt footers, crafted bag folders,
and messages that name what is wrong (no DDS)."""

from __future__ import annotations

import os
import struct

import pytest
from test_analysis import run, write_recording

from igp_sim.recording.reader import McapScanner
from igp_sim.recording.writer import MAGIC


def truncated(tmp_path, name: str = 'cut.mcap', keep: float = 0.5):
    """A recording cut mid-file (as after SIGKILL) and its complete original."""
    (whole,) = write_recording(str(tmp_path / f'whole_{name}'), messages=60, chunk_size=20_000)
    cut = tmp_path / name
    data = whole.read_bytes()
    cut.write_bytes(data[:int(len(data) * keep)])
    return cut, whole


def messages_in(path) -> int:
    scanner = McapScanner(path)
    return sum(1 for _ in scanner.messages())


def test_recover_refuses_an_existing_output_unless_forced(tmp_path, capsys):
    cut, whole = truncated(tmp_path)
    original = whole.read_bytes()
    code, _, err = run('recover', str(cut), '-o', str(whole), capsys=capsys)
    assert code == 2 and f'output {whole} exists' in err and '--force' in err
    assert whole.read_bytes() == original
    code, out, err = run('recover', str(cut), '-o', str(whole), '--force', capsys=capsys)
    assert code == 0, err
    assert 0 < messages_in(whole) < 60 * 2 + 3


@pytest.mark.parametrize('kind', ['symlink', 'fifo', 'folder'])
def test_recover_never_replaces_anything_but_a_regular_file(tmp_path, capsys, kind):
    cut, whole = truncated(tmp_path)
    out = tmp_path / 'out'
    if kind == 'symlink':
        out.symlink_to(whole)
    elif kind == 'fifo':
        os.mkfifo(out)
    else:
        out.mkdir()
    before = os.lstat(out)
    code, _, err = run('recover', str(cut), '-o', str(out), '--force', capsys=capsys)
    expected = {'symlink': 'a symlink', 'fifo': 'a FIFO', 'folder': 'a folder'}[kind]
    assert code == 2 and f'output {out} is {expected}; refusing to replace it' in err
    after = os.lstat(out)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)
    assert not list(tmp_path.glob('.*.tmp'))


def test_recover_in_place_refuses_a_symlink_and_reads_no_fifo(tmp_path, capsys):
    cut, _ = truncated(tmp_path)
    link = tmp_path / 'link.mcap'
    link.symlink_to(cut)
    code, _, err = run('recover', str(link), capsys=capsys)
    assert code == 2 and f'{link} is a symlink' in err and link.is_symlink()
    fifo = tmp_path / 'pipe.mcap'
    os.mkfifo(fifo)
    code, _, err = run('recover', str(fifo), '-o', str(tmp_path / 'x.mcap'), capsys=capsys)
    assert code == 2 and f'{fifo} is a FIFO' in err  # refused before opening (no hang)
    # a symlink as the input of -o is fine: only the output is replaced
    code, _, err = run('recover', str(link), '-o', str(tmp_path / 'y.mcap'), capsys=capsys)
    assert code == 0, err


@pytest.mark.parametrize('field', ['summary_start', 'summary_offset_start', 'summary_crc'])
def test_a_corrupt_footer_is_not_complete_and_recover_repairs_it(tmp_path, capsys, field):
    from mcap.reader import make_reader
    (path,) = write_recording(str(tmp_path / 'ok.mcap'), messages=30)
    data = bytearray(path.read_bytes())
    footer = len(data) - 8 - 29  # Footer record: opcode, length, 8 + 8 + 4 bytes
    assert data[footer] == 0x02
    position = {'summary_start': 9, 'summary_offset_start': 17, 'summary_crc': 25}[field]
    data[footer + position] ^= 0x10
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    scanner = McapScanner(bad)
    with pytest.raises(ValueError, match=f'{bad}: corrupt footer .* at byte {footer}'):
        for _ in scanner.messages():
            pass
    assert not scanner.complete and scanner.message_count == 30 * 2 + 2
    code, out, err = run('recover', str(bad), capsys=capsys)
    assert code == 0 and 'broke: corrupt footer' in out, err
    with open(bad, 'rb') as f:
        reader = make_reader(f)
        assert reader.get_summary().statistics.message_count == 30 * 2 + 2
        assert sum(1 for _ in reader.iter_messages()) == 30 * 2 + 2
    code, out, _ = run('recover', str(bad), capsys=capsys)
    assert code == 0 and 'was complete' in out


def test_a_record_that_does_not_parse_gets_a_reason(tmp_path, capsys):
    bad = tmp_path / 'header.mcap'
    bad.write_bytes(MAGIC + struct.pack('<BQ', 0x01, 0) + MAGIC)
    code, _, err = run('analyze', str(bad), capsys=capsys)
    assert code == 2
    assert 'corrupt record (opcode 0x01): ' in err and '):  at' not in err
    reason = err.split('corrupt record (opcode 0x01): ')[1].split(' at byte')[0]
    assert reason.strip(), err
