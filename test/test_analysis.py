"""Per-mesh-cycle analysis and the igp-sim analyze/plot/export/recover commands (no DDS)."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from igp_sim.cli.main import main as igp_sim
from igp_sim.recording import schemas
from igp_sim.recording.analysis import mesh_cycles, summarize
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.dataset import PUMP_METADATA, load_recording
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.synthetic import VOLUME_LABELS, SyntheticPump

T0 = 1_700_000_000_000_000_000


def brute_force(t, angle, p, teeth):
    """Per-cycle max/min/argmax by a plain loop (the reference for the vectorized code)."""
    cycle_angle = 2 * math.pi / teeth
    k = np.floor(np.unwrap(angle) / cycle_angle)
    out = {}
    for cycle in np.unique(k):
        idx = np.flatnonzero(k == cycle)
        values = p[idx]
        if np.all(np.isnan(values)):
            out[int(cycle)] = (math.nan, math.nan, math.nan)
            continue
        j = idx[np.nanargmax(values)]
        out[int(cycle)] = (np.nanmax(values), np.nanmin(values), angle[j])
    return out


def write_recording(output: str, messages: int = 120, pump: SyntheticPump | None = None,
                    teeth_metadata: int | None = None, topic_prefix: str = '', **kwargs):
    pump = pump or SyntheticPump()
    bag = BagWriter(OutputLayout.resolve(output), **kwargs)
    if teeth_metadata is not None:
        bag.set_metadata(PUMP_METADATA, {'node': '/pump_node',
                                         'teeth_pinion': str(teeth_metadata)})
    array = 'std_msgs/msg/Float64MultiArray'
    pressure = bag.add_topic(TopicMetadata(f'{topic_prefix}/pressure', array,
                                           type_description_hash=schemas.type_hash(array)))
    volume = bag.add_topic(TopicMetadata(f'{topic_prefix}/volume', array))
    speed = bag.add_topic(TopicMetadata(f'{topic_prefix}/speed', 'std_msgs/msg/Float64'))
    for i in range(messages):
        log = T0 + i * pump.message_period_ns()
        bag.write(pressure, pump.message_bytes(i), log, log, sequence=i + 1)
        bag.write(volume, pump.message_bytes(i, VOLUME_LABELS), log, log, sequence=i + 1)
        if i % 20 == 0:
            bag.write(speed, pump.speed_bytes(), log, log)
    return bag.close()


def run(*args: str, capsys) -> tuple[int, str, str]:
    code = igp_sim(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('speed', [157.08, -80.0])
def test_cycles_match_a_brute_force_reference(speed):
    pump = SyntheticPump(speed=speed)
    s = pump.samples(0, 40_000)
    table = mesh_cycles(s['t'], s['angle'], s['p1'], s['p2'], teeth_pinion=13)
    for name in ('p1', 'p2'):
        reference = brute_force(s['t'], s['angle'], s[name], 13)
        assert sorted(reference) == sorted(table.cycle.tolist())
        for i, cycle in enumerate(table.cycle):
            peak, low, at = reference[int(cycle)]
            np.testing.assert_equal(getattr(table, f'{name}_max')[i], peak)
            np.testing.assert_equal(getattr(table, f'{name}_min')[i], low)
            np.testing.assert_equal(getattr(table, f'{name}_max_angle')[i], at)
    assert not table.complete[0] and not table.complete[-1] and table.complete[1:-1].all()
    complete = table.complete
    np.testing.assert_allclose(table.speed[complete], speed, rtol=1e-9)
    cycle_angle = 2 * math.pi / 13
    # the synthetic peaks sit at 0.5 (p1) and 0.55 (p2) of the mesh cycle
    np.testing.assert_allclose(table.p1_max_phase[complete] / cycle_angle, 0.5, atol=0.01)
    np.testing.assert_allclose(table.p2_max_phase[complete] / cycle_angle, 0.55, atol=0.01)
    summary = summarize(table)
    assert summary['complete_cycles'] == complete.sum() and summary['gaps'] == 0
    assert summary['p1_max']['max'] == np.nanmax(table.p1_max[complete])


def test_a_lost_message_is_a_gap_not_a_cycle():
    s = SyntheticPump().samples(0, 20_000)
    keep = np.ones(20_000, dtype=bool)
    keep[9_000:9_200] = False  # one message of 200 samples missing
    table = mesh_cycles(*(s[k][keep] for k in ('t', 'angle', 'p1', 'p2')))
    assert table.gaps == 1
    assert (~table.complete).sum() == 4  # both ends of both stretches


def test_analyze_json_reads_teeth_from_the_recording(tmp_path, capsys):
    pump = SyntheticPump(teeth_pinion=11)
    (path,) = write_recording(str(tmp_path / 'z11.mcap'), pump=pump, teeth_metadata=11)
    code, out, err = run('analyze', str(path), '--json', '--cycles', capsys=capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc['teeth_pinion_source'] == 'recording' and doc['summary']['teeth_pinion'] == 11
    assert doc['samples'] == 120 * 200 and doc['lost_messages'] == 0
    s = pump.samples(0, 120 * 200)
    table = mesh_cycles(s['t'], s['angle'], s['p1'], s['p2'], teeth_pinion=11)
    assert [c['p1_max'] for c in doc['cycles']] == table.p1_max.tolist()
    assert doc['summary']['speed']['mean'] == pytest.approx(pump.speed, rel=1e-9)
    phase = doc['summary']['p1_max_phase_mean'] / doc['summary']['cycle_angle']
    assert phase == pytest.approx(0.5, abs=0.01)
    code, out, _ = run('analyze', str(path), '--json', '--teeth-pinion', '13',
                       '--summary-only', capsys=capsys)
    doc = json.loads(out)
    assert doc['teeth_pinion_source'] == '--teeth-pinion' and 'cycles' not in doc


def test_analyze_text_and_split_files_agree_with_one_file(tmp_path, capsys):
    (single,) = write_recording(str(tmp_path / 'one.mcap'))
    parts = write_recording(str(tmp_path / 'split'), split_size=60_000, chunk_size=20_000)
    assert len(parts) > 2
    code, out, err = run('analyze', str(single), capsys=capsys)
    assert code == 0, err
    assert 'pressure topic: /pressure (120 messages, 24000 samples); teeth_pinion 13 (default)' \
        in out
    assert 'summary over' in out and 'p1 peak' in out
    one = json.loads(run('analyze', str(single), '--json', '--cycles', capsys=capsys)[1])
    folder = json.loads(run('analyze', str(tmp_path / 'split'), '--json', '--cycles',
                            capsys=capsys)[1])
    shuffled = json.loads(run('analyze', *map(str, reversed(parts)), '--json', '--cycles',
                              capsys=capsys)[1])
    assert one['cycles'] == folder['cycles'] == shuffled['cycles']
    assert folder['files'] == [str(p) for p in parts]


def test_rosbag2_bag_with_a_namespace_is_analyzed(tmp_path, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    pump = SyntheticPump()
    bag = tmp_path / 'ros2_bag'
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        pressure = writer.add_connection('/pump/pressure', 'std_msgs/msg/Float64MultiArray',
                                         typestore=store)
        other = writer.add_connection('/pump/pressure_raw', 'std_msgs/msg/Float64',
                                      typestore=store)
        for i in range(60):
            writer.write(pressure, T0 + i * 10_000_000, pump.message_bytes(i))
            writer.write(other, T0 + i * 10_000_000, pump.speed_bytes())
    code, out, err = run('analyze', str(bag), '--json', '--summary-only', capsys=capsys)
    assert code == 0, err
    doc = json.loads(out)
    assert doc['pressure_topic'] == '/pump/pressure' and doc['samples'] == 60 * 200


def test_corrupt_file_is_named_and_the_readable_part_analyzed(tmp_path, capsys):
    from mcap.reader import make_reader
    (path,) = write_recording(str(tmp_path / 'ok.mcap'), chunk_size=100_000)
    with open(path, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    data = bytearray(path.read_bytes())
    data[chunks[3].chunk_start_offset + 200] ^= 0x55
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(bytes(data))
    code, out, err = run('analyze', str(bad), '--json', '--summary-only', capsys=capsys)
    assert code == 1
    assert f'{bad}: corrupt chunk' in err and f'at byte {chunks[3].chunk_start_offset}' in err
    doc = json.loads(out)
    assert 0 < doc['samples'] < 120 * 200 and doc['problems']
    junk = tmp_path / 'junk.mcap'
    junk.write_bytes(b'not an mcap file at all')
    code, _, err = run('analyze', str(junk), capsys=capsys)
    assert code == 2 and 'junk.mcap: not an MCAP file' in err


def test_plot_writes_a_report_figure(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'))
    figure = tmp_path / 'report.png'
    code, out, err = run('plot', str(path), '-o', str(figure), capsys=capsys)
    assert code == 0, err
    data = figure.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 50_000


def test_export_csv_has_every_sample_in_si_units(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=20)
    out_csv = tmp_path / 'run.csv'
    code, out, err = run('export', str(path), '--csv', str(out_csv), capsys=capsys)
    assert code == 0 and '4000 rows' in out, err
    with open(out_csv) as f:
        rows = list(csv.reader(f))
    assert rows[0] == ['t_s', 'angle_rad', 'p1_Pa', 'p2_Pa', 'V1_m3', 'V2_m3', 'V_m3']
    assert len(rows) == 4001
    s = SyntheticPump().samples(0, 4000)
    for j, name in enumerate(('t', 'angle', 'p1', 'p2', 'V1', 'V2', 'V')):
        values = np.array([float(r[j]) if r[j] else math.nan for r in rows[1:]])
        np.testing.assert_array_equal(values, s[name])  # exact: 17 significant digits
    assert rows[1][2] == ''  # no cell at the start of the mesh cycle: empty, not "nan"


def test_recover_command_and_lost_message_count(tmp_path, capsys):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=30)
    code, out, _ = run('recover', str(path), capsys=capsys)
    assert code == 0 and 'was complete' in out
    recording = load_recording([path])
    assert recording.lost_messages == 0 and recording.parameter('teeth_pinion') is None


def test_module_entry_point_runs(tmp_path):
    (path,) = write_recording(str(tmp_path / 'run.mcap'), messages=10)
    proc = subprocess.run([sys.executable, '-m', 'igp_sim', 'analyze', str(path),
                           '--summary-only'], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and 'summary over' in proc.stdout, proc.stderr
