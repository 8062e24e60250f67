"""Fault events in recordings (no DDS): the ``faults/events`` message read back exactly, and
``igp-sim analyze`` counting the messages a dropout removed from the stream, told apart from
other losses, with and without the events topic in the recording."""

from __future__ import annotations

import json

import pytest
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.serialization import deserialize_message, serialize_message

from igp_sim.cli.main import main as igp_sim
from igp_sim.instrument.fault_events import FaultEvent
from igp_sim.recording import schemas
from igp_sim.recording.analysis import MissingRun, account_missing, missing_runs
from igp_sim.recording.bag import BagWriter, OutputLayout
from igp_sim.recording.cdr import (
    CdrError,
    decode_diagnostic_status,
    encode_diagnostic_status,
)
from igp_sim.recording.fault_events import EVENT_TYPE, event_of, event_status, fault_windows
from igp_sim.recording.metadata import TopicMetadata
from igp_sim.recording.synthetic import SyntheticPump

T0 = 1_700_000_000_000_000_000
RATE, N = 1000.0, 10  # 1 kHz, 100 messages/s: a 0.5 s dropout removes 50 messages


def ros_status(event: FaultEvent) -> DiagnosticStatus:
    """The rclpy message of ``event`` (built from our fields, serialized by rclpy)."""
    fields = event_status(event, 'rig-1')
    return DiagnosticStatus(level=bytes([fields.level]), name=fields.name,
                            message=fields.message, hardware_id=fields.hardware_id,
                            values=[KeyValue(key=k, value=v) for k, v in fields.values])


def test_an_event_reads_back_exactly_from_rclpys_bytes():
    event = FaultEvent('burst-3', 'dropout', 'both', 'end', 6_499_999, 6_499_999 / 1e6)
    data = serialize_message(ros_status(event))
    status = decode_diagnostic_status(data)
    assert (status.level, status.hardware_id) == (0, 'rig-1')
    assert event_of(status) == event  # the index and the float64 t, bit for bit
    assert dict(status.values)['t'] == repr(6_499_999 / 1e6)
    # our encoder writes what rclpy reads
    again = deserialize_message(encode_diagnostic_status(status), DiagnosticStatus)
    assert [(kv.key, kv.value) for kv in again.values] == list(status.values)
    for bad in (data[:9], data[:-3], b'\x00\x01\x00\x00\x01' + b'\xff' * 8):
        with pytest.raises(CdrError):
            decode_diagnostic_status(bad)


def test_windows_pair_starts_and_ends_by_name():
    def ev(name, edge, index):
        return FaultEvent(name, 'stuck', 'p1', edge, index, index / RATE)

    windows = fault_windows([(0, ev('a', 'start', 5)), (0, ev('b', 'end', 3)),
                             (10, ev('a', 'end', 9)), (20, ev('a', 'start', 30))])
    assert [(w.name, w.first, w.last) for w in windows] == [('a', 5, 9), ('a', 30, None)]
    assert windows[0].messages(N) == 1 and windows[1].messages(N) is None


def test_missing_runs_and_their_messages():
    bounds = [[k * N / RATE, (k * N + N - 1) / RATE] for k in (0, 1, 4, 5)]
    bounds += [[0.0, (N - 1) / RATE]]  # t goes back: another stream, not a gap
    runs = missing_runs(bounds, [N] * 5, RATE)
    assert runs == [MissingRun(2 * N, 2 * N, 4 * N - 1)]
    assert account_missing(runs, None, [0, 4 * N], N) == {
        'gaps': 1, 'samples': 2 * N, 'messages': 2, 'dropped_by_faults': None, 'other': None}


def write(path, dropped: range, lost: int | None, events: bool, seconds: float = 2.0):
    """``seconds`` of pressure at RATE with the messages in ``dropped`` withheld by a dropout
    (never published: its events on /faults/events if ``events``) and message ``lost``
    published but lost on the way (its DDS sequence number is skipped)."""
    pump = SyntheticPump(sample_rate=RATE, samples_per_message=N)
    bag = BagWriter(OutputLayout.resolve(str(path)))
    array = 'std_msgs/msg/Float64MultiArray'
    pressure = bag.add_topic(TopicMetadata('/pressure', array,
                                           type_description_hash=schemas.type_hash(array)))
    channel = bag.add_topic(TopicMetadata('/faults/events', EVENT_TYPE)) if events else None
    period = pump.message_period_ns()
    sequence = 0
    for i in range(round(seconds * RATE / N)):
        log = T0 + i * period
        if channel is not None and i in (dropped.start, dropped.stop):
            edge, k = ('start', i * N) if i == dropped.start else ('end', i * N - 1)
            data = serialize_message(ros_status(
                FaultEvent('dropout-0', 'dropout', 'both', edge, k, k / RATE)))
            bag.write(channel, data, log, log)
        if i in dropped:
            continue
        sequence += 1
        if i != lost:
            bag.write(pressure, pump.message_bytes(i), log, log, sequence=sequence)
    return bag.close()[0]


def analyze(path, capsys, *args):
    code = igp_sim(['analyze', str(path), *args])
    out, err = capsys.readouterr()
    assert code == 0, err
    return out


def test_analyze_counts_the_messages_a_dropout_removed(tmp_path, capsys):
    path = write(tmp_path / 'campaign.mcap', range(60, 110), lost=150, events=True)
    doc = json.loads(analyze(path, capsys, '--json'))
    assert doc['missing_messages'] == {
        'gaps': 2, 'samples': 51 * N, 'messages': 51, 'dropped_by_faults': 50, 'other': 1,
        'samples_per_message': N}
    assert doc['faults_topic'] == '/faults/events'
    (window,) = doc['faults']
    assert (window['name'], window['first'], window['last'], window['messages_dropped']) == \
        ('dropout-0', 600, 1099, 50)
    assert window['t_first'] == 0.6 and window['t_last'] == 1.099
    text = analyze(path, capsys)
    assert 'messages missing from /pressure: 51 in 2 gaps, 50 of them dropped by dropout ' \
           'faults and 1 for other reasons (lost on the way or before the recorder; 1 lost ' \
           'messages by sequence numbers)' in text
    assert 'dropout-0: dropout on both, samples 600 .. 1099 (t 0.600000 .. 1.099000 s), ' \
           '50 messages dropped' in text


def test_without_events_the_missing_messages_are_counted_not_explained(tmp_path, capsys):
    path = write(tmp_path / 'plain.mcap', range(60, 110), lost=None, events=False)
    doc = json.loads(analyze(path, capsys, '--json'))
    assert doc['missing_messages']['messages'] == 50
    assert doc['missing_messages']['dropped_by_faults'] is None and doc['faults'] == []
    text = analyze(path, capsys)
    assert 'messages missing from /pressure: 50 in 1 gap (0 lost messages by sequence ' \
           'numbers; no faults/events in the recording' in text
