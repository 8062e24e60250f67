"""Per-mesh-cycle flow and torque of a recorded delivery topic, and igp-sim analyze/plot on it
(no DDS): against a plain loop over the cycles, fed in any message split, with gaps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from igp_sim.cli.main import main as igp_sim
from igp_sim.recording import schemas
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.cdr import Dimension, encode_float64_multi_array
from igp_sim.recording.dataset import PUMP_METADATA
from igp_sim.recording.delivery import DELIVERY_CHANNELS, DeliveryCycles, summarize_delivery
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.synthetic import PRESSURE_LABELS, SyntheticPump

RATE, N, TEETH, SPEED = 20_000.0, 200, 13, 157.08
T0 = 1_700_000_000_000_000_000


def delivery(start: int, n: int) -> np.ndarray:
    """Synthetic delivery rows: flow and torque ripple at the mesh frequency, slowly growing."""
    k = np.arange(start, start + n, dtype=np.float64)
    t = k / RATE
    theta = SPEED * t
    u = theta * TEETH / (2 * math.pi)  # mesh cycles turned
    flow = 1.2e-4 * (1 + 0.05 * np.cos(2 * math.pi * u)) * (1 + 1e-3 * np.floor(u))
    torque = 20.0 + 3.0 * np.sin(2 * math.pi * u) ** 2 + 0.01 * np.floor(u)
    p_out = 1e7 + 1e5 * np.floor(u)
    return np.column_stack([t, np.mod(theta, 2 * math.pi), flow, torque, p_out])


def brute_force(rows: np.ndarray) -> dict[int, tuple]:
    """Per cycle: mean, min, max of flow and torque, mean outlet pressure (a plain loop)."""
    k = np.floor(np.unwrap(rows[:, 1]) / (2 * math.pi / TEETH))
    out = {}
    for cycle in np.unique(k):
        r = rows[k == cycle]
        out[int(cycle)] = (r[:, 2].mean(), r[:, 2].min(), r[:, 2].max(), r[:, 3].mean(),
                           r[:, 3].min(), r[:, 3].max(), r[:, 4].mean())
    return out


def table_of(rows: np.ndarray, pieces: list[int]) -> object:
    cycles = DeliveryCycles(TEETH)
    at = 0
    for size in pieces:
        cycles.add(*(rows[at:at + size, i] for i in range(5)))
        at += size
    return cycles.finish()


@pytest.mark.parametrize('pieces', [[12_000], [200] * 60, [1, 7, 5000, 3, 6989]])
def test_cycles_match_a_plain_loop_whatever_the_message_split(pieces):
    rows = delivery(0, 12_000)
    table = table_of(rows, pieces)
    reference = brute_force(rows)
    assert table.cycle.tolist() == sorted(reference)
    for i, cycle in enumerate(table.cycle):
        got = (table.flow_mean[i], table.flow_min[i], table.flow_max[i], table.torque_mean[i],
               table.torque_min[i], table.torque_max[i], table.outlet_pressure_mean[i])
        np.testing.assert_allclose(got, reference[int(cycle)], rtol=1e-12)
    assert not table.complete[0] and not table.complete[-1] and table.complete[1:-1].all()
    ripple = (table.flow_max - table.flow_min) / table.flow_mean
    np.testing.assert_array_equal(table.flow_ripple, ripple)
    # the synthetic flow swings by +-5 %: a ripple of 0.1 per complete cycle
    np.testing.assert_allclose(table.flow_ripple[table.complete], 0.1, rtol=2e-3)
    summary = summarize_delivery(table)
    use = table.complete
    weights = table.samples[use]
    assert summary['mean_flow'] == pytest.approx(
        np.average(table.flow_mean[use], weights=weights), rel=1e-12)
    assert summary['mean_torque'] == pytest.approx(21.5 + 0.01 * np.average(
        table.cycle[use], weights=weights), rel=1e-3)
    assert summary['flow_ripple']['mean'] == pytest.approx(0.1, rel=2e-3)


def test_a_lost_message_ends_a_run_and_its_cycles_are_partial():
    rows = delivery(0, 12_000)
    kept = np.concatenate([rows[:6000], rows[6200:]])  # one message of 200 samples lost
    table = table_of(kept, [200] * 59)
    assert table.gaps == 1
    partial = table.cycle[~table.complete].tolist()
    k_lost = int(np.floor(np.unwrap(rows[:, 1])[6000] / (2 * math.pi / TEETH)))
    # (a run's angle is unwrapped from its own first sample, as mesh_cycles does)
    k_back = int(np.floor(rows[6200, 1] / (2 * math.pi / TEETH)))
    assert partial == [table.cycle[0], k_lost, k_back, table.cycle[-1]]


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match='positive integer'):
        DeliveryCycles(0)
    with pytest.raises(ValueError, match='same length'):
        DeliveryCycles(13).add(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3))
    empty = DeliveryCycles(13).finish()
    assert len(empty) == 0 and summarize_delivery(empty)['mean_flow'] is None


def write_drive_recording(path: str, messages: int = 60) -> str:
    """pressure (the synthetic pump) and delivery at 100 messages/s, with teeth_pinion."""
    pump = SyntheticPump(sample_rate=RATE, samples_per_message=N, speed=SPEED)
    bag = BagWriter(OutputLayout.resolve(path))
    bag.set_metadata(PUMP_METADATA, {'node': '/pump_node', 'teeth_pinion': str(TEETH)})
    array = 'std_msgs/msg/Float64MultiArray'
    pressure = bag.add_topic(TopicMetadata('/pressure', array,
                                           type_description_hash=schemas.type_hash(array)))
    topic = bag.add_topic(TopicMetadata('/delivery', array))
    for i in range(messages):
        log = T0 + i * pump.message_period_ns()
        bag.write(pressure, pump.message_bytes(i, PRESSURE_LABELS), log, log, sequence=i + 1)
        data = encode_float64_multi_array(
            [Dimension('sample', N, N * 5), Dimension(','.join(DELIVERY_CHANNELS), 5, 5)],
            delivery(i * N, N))
        bag.write(topic, data, log, log, sequence=i + 1)
    (out,) = bag.close()
    return str(out)


def test_analyze_reports_the_delivery_of_a_recording(tmp_path, capsys):
    path = write_drive_recording(str(tmp_path / 'drive.mcap'))
    assert igp_sim(['analyze', path, '--json', '--cycles']) == 0
    doc = json.loads(capsys.readouterr().out)
    reference = table_of(delivery(0, 60 * N), [60 * N])
    assert doc['delivery']['topic'] == '/delivery'
    assert [c['flow_mean'] for c in doc['delivery']['cycles']] == \
        pytest.approx(reference.flow_mean.tolist(), rel=1e-12)
    expected = summarize_delivery(reference)
    for name in ('mean_flow', 'mean_torque', 'mean_outlet_pressure'):
        assert doc['delivery']['summary'][name] == pytest.approx(expected[name], rel=1e-12)
    assert doc['delivery']['summary']['torque_ripple'] == pytest.approx(
        expected['torque_ripple'], rel=1e-12)
    assert igp_sim(['analyze', path]) == 0
    text = capsys.readouterr().out
    assert 'delivery topic: /delivery' in text and 'torque ripple' in text
    flow = summarize_delivery(reference)['mean_flow'] * 6e4
    assert f'mean flow     {flow:.4f} L/min' in text


def test_plot_draws_the_drive_figure_and_refuses_a_recording_without_delivery(tmp_path, capsys):
    path = write_drive_recording(str(tmp_path / 'drive.mcap'))
    figure = tmp_path / 'drive.png'
    assert igp_sim(['plot', path, '--delivery', '-o', str(figure)]) == 0
    data = figure.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 30_000
    capsys.readouterr()
    bag = BagWriter(OutputLayout.resolve(str(tmp_path / 'plain.mcap')))
    array = 'std_msgs/msg/Float64MultiArray'
    pressure = bag.add_topic(TopicMetadata('/pressure', array))
    bag.write(pressure, SyntheticPump().message_bytes(0), T0, T0)
    (plain,) = bag.close()
    assert igp_sim(['plot', str(plain), '--delivery', '-o', str(figure)]) != 0
    assert 'no delivery samples' in capsys.readouterr().err
