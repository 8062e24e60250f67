"""Offline tools on recordings that are unusual but legitimate (a pump restart inside one
recording, parameter snapshots, files given twice) or crafted (bad metadata, bad labels):
right numbers or a clear refusal, never a traceback (no DDS)."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from test_analysis import T0, run, write_recording

from igp_sim.recording import schemas
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.cdr import Dimension, encode_float64_multi_array
from igp_sim.recording.dataset import PUMP_METADATA
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.synthetic import VOLUME_LABELS, SyntheticPump

ARRAY = 'std_msgs/msg/Float64MultiArray'


def write_segments(output: str, segments: list[tuple[SyntheticPump, int, int | None]],
                   snapshot_after: int = 2, first_sequence: int = 1):
    """One recording of several pump runs, one after the other in receive time: each
    ``(pump, messages, teeth stored)`` starts at t = 0 again (a restart) and, like the
    recorder, stores the pump's parameters shortly after the run starts.
    """
    bag = BagWriter(OutputLayout.resolve(output))
    pressure = bag.add_topic(TopicMetadata('/pressure', ARRAY,
                                           type_description_hash=schemas.type_hash(ARRAY)))
    volume = bag.add_topic(TopicMetadata('/volume', ARRAY))
    log = T0
    sequence = first_sequence
    for pump, messages, teeth in segments:
        for i in range(messages):
            if teeth is not None and i == snapshot_after:
                bag.set_metadata(PUMP_METADATA, {'node': '/pump_node',
                                                 'teeth_pinion': str(teeth)})
            bag.write(pressure, pump.message_bytes(i), log, log, sequence=sequence)
            bag.write(volume, pump.message_bytes(i, VOLUME_LABELS), log + 1000, log + 1000,
                      sequence=sequence)
            sequence += 1
            log += pump.message_period_ns()
    return bag.close()


def read_csv(path):
    with open(path) as f:
        return list(csv.reader(f))


def test_export_prints_t_as_its_grid_value(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=3)
    out_csv = tmp_path / 'run.csv'
    assert run('export', str(path), '--csv', str(out_csv), capsys=capsys)[0] == 0
    rows = read_csv(out_csv)
    t = [r[0] for r in rows[1:]]
    assert t[3] == '0.00015' and t[599] == '0.02995'  # %.17g gave 0.00014999999999999999
    assert all(cell == repr(float(cell)) for row in rows[1:] for cell in row if cell)


def test_analyze_prints_the_summary_and_the_cycles_on_request(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=120)
    code, out, err = run('analyze', str(path), capsys=capsys)
    assert code == 0, err
    assert 'summary over' in out and 'p2_max[MPa]' not in out and '--cycles' in out
    assert len(out.splitlines()) < 15
    code, out, _ = run('analyze', str(path), '--cycles', capsys=capsys)
    table = [line for line in out.splitlines() if line[:7].strip().isdigit()]
    assert code == 0 and 'p2_max[MPa]' in out and len(table) == 390  # 1.2 s, 157.08 rad/s, z 13


def test_export_pairs_volumes_within_a_stream_segment_after_a_restart(tmp_path, capsys):
    first, second = SyntheticPump(speed=157.08), SyntheticPump(speed=100.0)
    (path,) = write_segments(str(tmp_path / 'restart.mcap'),
                             [(first, 30, None), (second, 20, None)])
    out_csv = tmp_path / 'restart.csv'
    code, out, err = run('export', str(path), '--csv', str(out_csv), capsys=capsys)
    assert code == 0 and '10000 rows' in out, err
    rows = read_csv(out_csv)
    assert rows[0][4:] == ['V1_m3', 'V2_m3', 'V_m3']
    got = np.array([[float(c) for c in r[4:]] for r in rows[1:]])
    expected = np.vstack([
        np.column_stack([first.samples(0, 6000)[k] for k in ('V1', 'V2', 'V')]),
        np.column_stack([second.samples(0, 4000)[k] for k in ('V1', 'V2', 'V')])])
    np.testing.assert_array_equal(got, expected)  # t alone matched segment 2 to segment 1


def test_analysis_uses_the_parameter_snapshot_in_force_for_each_part(tmp_path, capsys):
    z13, z11 = SyntheticPump(teeth_pinion=13), SyntheticPump(teeth_pinion=11)
    (path,) = write_segments(str(tmp_path / 'two.mcap'), [(z13, 100, 13), (z11, 100, 11)])
    code, out, err = run('analyze', str(path), '--json', capsys=capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert [(p['teeth_pinion'], p['teeth_pinion_source'], p['samples'])
            for p in doc['parts']] == [(13, 'recording', [0, 20_000]),
                                       (11, 'recording', [20_000, 40_000])]
    for part in doc['parts']:
        summary = part['summary']
        assert summary['p1_max_phase_mean'] / summary['cycle_angle'] == \
            pytest.approx(0.5, abs=0.01)
        assert summary['speed']['mean'] == pytest.approx(157.08, rel=1e-9)
    assert 'summary' not in doc  # no single summary over two gear sets
    code, out, _ = run('analyze', str(path), capsys=capsys)
    assert 'in 2 parts of different teeth_pinion' in out and out.count('summary over') == 2
    code, out, err = run('plot', str(path), '-o', str(tmp_path / 'two.png'), capsys=capsys)
    assert code == 0 and 'the figure shows the longest' in err, err


@pytest.mark.parametrize('stored', ['1e300', '-5', 'nan', 'abc', '13.5'])
def test_invalid_stored_teeth_fall_back_loudly(tmp_path, capsys, stored):
    bag = BagWriter(OutputLayout.resolve(str(tmp_path / 'meta.mcap')))
    bag.set_metadata(PUMP_METADATA, {'node': '/pump_node', 'teeth_pinion': stored})
    handle = bag.add_topic(TopicMetadata('/pressure', ARRAY))
    pump = SyntheticPump()
    for i in range(40):
        bag.write(handle, pump.message_bytes(i), T0 + i * 10_000_000, T0 + i * 10_000_000)
    (path,) = bag.close()
    code, out, err = run('analyze', str(path), '--json', capsys=capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc['teeth_pinion_source'] == 'default' and doc['summary']['teeth_pinion'] == 13
    assert f"teeth_pinion': invalid value {stored!r}" in err and '[6, 200]' in err
    assert 'used the default 13 (give --teeth-pinion' in err


def test_the_same_recording_twice_is_read_once(tmp_path, capsys, monkeypatch):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=60)
    copy = tmp_path / 'copy.mcap'
    shutil.copyfile(path, copy)
    once = json.loads(run('analyze', str(path), '--json', capsys=capsys)[1])
    monkeypatch.chdir(tmp_path)
    for args in ([str(path), 'run.mcap'], [str(path), str(copy)], [str(tmp_path), str(path)]):
        code, out, err = run('analyze', *args, '--json', capsys=capsys)
        doc = json.loads(out)
        assert code == 0 and doc['samples'] == once['samples'] == 60 * 200, (args, err)
        assert doc['summary'] == once['summary'] and doc['summary']['gaps'] == 0
        assert 'read once' in err


def test_unrelated_recordings_report_no_lost_messages(tmp_path, capsys):
    (a,) = write_segments(str(tmp_path / 'a.mcap'), [(SyntheticPump(), 30, None)])
    (b,) = write_segments(str(tmp_path / 'b.mcap'), [(SyntheticPump(speed=90.0), 30, None)],
                          first_sequence=5000)
    code, out, err = run('analyze', str(a), str(b), '--json', capsys=capsys)
    doc = json.loads(out)
    assert code == 0 and doc['lost_messages'] == 0 and doc['samples'] == 2 * 30 * 200, err
    split = write_recording(str(tmp_path / 'split'), messages=120, split_size=60_000,
                            chunk_size=20_000)
    (split[1]).unlink()  # a missing part of one split set: its messages are lost
    doc = json.loads(run('analyze', str(tmp_path / 'split'), '--json', capsys=capsys)[1])
    assert doc['lost_messages'] > 0


def labelled(tmp_path, labels: str):
    bag = BagWriter(OutputLayout.resolve(str(tmp_path / f'{labels.replace(",", "_")}.mcap')))
    handle = bag.add_topic(TopicMetadata('/pressure', ARRAY))
    k = len(labels.split(','))
    rows = np.arange(10.0 * k).reshape(10, k)
    data = encode_float64_multi_array([Dimension('sample', 10, 10 * k),
                                       Dimension(labels, k, k)], rows)
    for i in range(3):
        bag.write(handle, data, T0 + i, T0 + i)
    return bag.close()[0]


@pytest.mark.parametrize('command', ['analyze', 'plot', 'export'])
def test_wrong_channels_are_a_clear_error(tmp_path, capsys, command):
    path = labelled(tmp_path, 'a,b,c,d')
    extra = {'analyze': [], 'plot': ['-o', str(tmp_path / 'x.png')],
             'export': ['--csv', str(tmp_path / 'x.csv')]}[command]
    code, _, err = run(command, str(path), *extra, capsys=capsys)
    assert code == 2 and '/pressure has channels a,b,c,d' in err, err
    assert ('needs t,angle,p1,p2' in err) if command != 'export' else ('needs t' in err)


def test_the_volume_topic_is_refused_by_analyze_and_exported_as_is(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=5)
    for command, extra in (('analyze', []), ('plot', ['-o', str(tmp_path / 'v.png')])):
        code, _, err = run(command, str(path), '--topic', '/volume', *extra, capsys=capsys)
        assert code == 2 and 'has channels t,angle,V1,V2,V, not p1,p2' in err, err
    out_csv = tmp_path / 'v.csv'
    code, out, err = run('export', str(path), '--topic', '/volume', '--csv', str(out_csv),
                         capsys=capsys)
    assert code == 0 and '1000 rows' in out, err
    rows = read_csv(out_csv)
    assert rows[0] == ['t_s', 'angle_rad', 'V1_m3', 'V2_m3', 'V_m3']
    assert float(rows[1][2]) == SyntheticPump().samples(0, 1)['V1'][0]


@pytest.mark.parametrize('text, expected', [
    ('rosbag2_bagfile_information: [', 'not valid YAML'),
    ('- 1\n- 2\n', 'expected a mapping with rosbag2_bagfile_information'),
    ('rosbag2_bagfile_information: [1, 2]\n', 'found a list'),
    ('rosbag2_bagfile_information: {relative_file_paths: run.mcap}\n',
     'relative_file_paths must be a list'),
    ('rosbag2_bagfile_information: {relative_file_paths: [../..]}\n', "'../..' points outside"),
    ('rosbag2_bagfile_information: {relative_file_paths: [/etc/passwd]}\n',
     "'/etc/passwd' points outside"),
    ('rosbag2_bagfile_information: {relative_file_paths: [../outside.mcap]}\n',
     'points outside the bag folder'),
])
def test_bad_bag_metadata_is_refused(tmp_path, capsys, text, expected):
    write_recording(str(tmp_path / 'outside.mcap'), messages=3)
    bag = tmp_path / 'bag'
    bag.mkdir()
    write_recording(str(bag / 'run.mcap'), messages=3)
    (bag / 'metadata.yaml').write_text(text)
    code, out, err = run('analyze', str(bag), capsys=capsys)
    assert code == 2 and f'{bag / "metadata.yaml"}' in err and expected in err, err
    assert out == ''


def test_a_file_that_is_not_mcap_is_not_a_topic_problem(tmp_path, capsys):
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'PK\x03\x04 a zip file, say')
    code, _, err = run('analyze', str(junk), capsys=capsys)
    assert code == 2 and 'not an MCAP file' in err and 'no readable MCAP data' in err
    assert '--topic' not in err and 'used the messages before it' not in err


FIELDS_EXACT = ('cycle', 'samples', 'complete', 'first', 'p1_max', 'p1_min', 'p2_max',
                'p2_min', 't_start', 't_end')


def assert_same_table(got, ref):
    from igp_sim.recording.analysis import _FIELDS
    assert got.gaps == ref.gaps and got.teeth_pinion == ref.teeth_pinion
    for name in _FIELDS + ('first',):
        a, b = getattr(got, name), getattr(ref, name)
        if name in FIELDS_EXACT:
            np.testing.assert_array_equal(a, b, err_msg=name)
        else:  # angles: unwrapped piece by piece, equal to the last bits
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=name)


@pytest.mark.parametrize('speed', [157.08, -80.0, 2.0])
def test_cycle_accumulator_gives_the_table_of_all_samples_at_once(speed):
    from igp_sim.recording.analysis import CycleAccumulator, mesh_cycles
    s = SyntheticPump(speed=speed).samples(0, 40_000)
    keep = np.ones(40_000, dtype=bool)
    keep[9_000:9_200] = False  # a lost message
    keep[30_000] = False  # a lost sample
    columns = [np.concatenate((s[k][keep], s[k][:7_000]))  # then a restart (t from 0)
               for k in ('t', 'angle', 'p1', 'p2')]
    reference = mesh_cycles(*columns)
    assert reference.gaps == 3
    rng = np.random.default_rng(7)
    accumulator = CycleAccumulator(13)
    start = 0
    while start < len(columns[0]):
        stop = start + int(rng.integers(1, 3_000))
        accumulator.add(*(c[start:stop] for c in columns))
        start = stop
    assert_same_table(accumulator.finish(), reference)


def test_streamed_analysis_matches_the_in_memory_one_across_parts(tmp_path):
    from igp_sim.recording.analysis import mesh_cycles
    from igp_sim.recording.dataset import load_recording, stream_cycles, teeth_parts
    z13, z11 = SyntheticPump(teeth_pinion=13), SyntheticPump(teeth_pinion=11)
    (path,) = write_segments(str(tmp_path / 'two.mcap'), [(z13, 37, 13), (z11, 41, 11)])
    index = load_recording([path], volume=False, index_only=True)
    assert index.pressure.columns == {} and len(index.pressure) == 78 * 200
    full = load_recording([path])
    assert teeth_parts(index) == teeth_parts(full)
    streamed = stream_cycles(index, block_samples=333)  # blocks straddle the part boundary
    assert [p.teeth_pinion for p, _ in streamed] == [13, 11]
    for part, table in streamed:
        cut = slice(part.start, part.stop)
        ref = mesh_cycles(*(full.pressure.column(k)[cut] for k in ('t', 'angle', 'p1', 'p2')),
                          teeth_pinion=part.teeth_pinion)
        ref.first += part.start
        assert_same_table(table, ref)


def test_a_scalar_topic_and_an_out_of_range_teeth_count_are_refused(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=5)
    code, _, err = run('analyze', str(path), '--topic', '/speed', capsys=capsys)
    assert code == 2 and '/speed is a std_msgs/msg/Float64 topic, not ' \
        'std_msgs/msg/Float64MultiArray' in err, err
    with pytest.raises(SystemExit) as exit_:
        run('analyze', str(path), '--teeth-pinion', '0', capsys=capsys)
    assert exit_.value.code == 2
    assert "invalid value '0'; valid range [6, 200]" in capsys.readouterr().err
