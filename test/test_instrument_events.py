"""Fault names, the events of each fault's runs, and arming/clearing one fault by name, without
ROS: the events are checked against the samples the faults changed (the readings against
the ideal input), never against the declared windows."""

from __future__ import annotations

import numpy as np
import pytest

from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.fault_events import FaultEvent
from igp_sim.parameters import ParameterError

FS = 1000.0


def changed_runs(out: np.ndarray, ideal: np.ndarray, channel: int) -> list[tuple[int, int]]:
    """The runs [first, last] of samples where the reading differs from the ideal."""
    diff = ~((out[:, channel] == ideal[:, channel]) |
             (np.isnan(out[:, channel]) & np.isnan(ideal[:, channel])))
    d = np.diff(diff.astype(int), prepend=0, append=0)
    return list(zip(np.flatnonzero(d > 0).tolist(), (np.flatnonzero(d < 0) - 1).tolist(),
                    strict=True))


def feed(instrument: Instrument, ideal: np.ndarray, n: int) -> np.ndarray:
    out = []
    for first in range(0, len(ideal), n):
        out.append(instrument.process(first, ideal[first:first + n]))
        instrument.message_fate(first, len(out[-1]))
    return np.concatenate(out)


def windows(events: list[FaultEvent], name: str) -> list[tuple[int, int]]:
    mine = [e for e in events if e.name == name]
    assert [e.edge for e in mine] == ['start', 'end'] * (len(mine) // 2)
    for e in mine:
        assert e.t == e.index / FS
    return [(a.index, b.index) for a, b in zip(mine[::2], mine[1::2], strict=True)]


def test_names_default_to_kind_and_index_and_must_be_unique():
    faults = parse_faults('[{channel: p1, kind: stuck}, {name: leak, channel: p2, kind: nan}]')
    assert [f.name for f in faults] == ['stuck-0', 'leak']
    for text, value in [('[{name: a, channel: p1, kind: nan}, {name: a, channel: p2, '
                         'kind: nan}]', "'a'"),
                        ('[{name: nan-1, channel: p1, kind: nan}, {channel: p2, kind: nan}]',
                         "'nan-1'"),
                        ('[{name: "a b", channel: p1, kind: nan}]', "'a b'"),
                        ('[{name: 5, channel: p1, kind: nan}]', '5')]:
        with pytest.raises(ParameterError, match=f"field 'name': invalid value {value}"):
            parse_faults(text)


def test_events_give_the_exact_first_and_last_sample_of_each_fault():
    faults = parse_faults(
        '[{name: s, channel: p1, kind: stuck, start: 0.1003, duration: 0.05},'
        ' {name: o, channel: p2, kind: offset, value: 1.0, start: 0.2, duration: 0.0005},'
        ' {name: d, kind: dropout, start: 0.31, duration: 0.02},'
        ' {name: late, channel: p1, kind: nan, start: 0.9}]')
    ideal = np.column_stack([np.arange(1000.0), np.zeros(1000)])
    instrument = Instrument(TransducerSettings(), FS, faults)
    out = feed(instrument, ideal, 50)
    events = instrument.take_events()
    assert windows(events, 's') == [(101, 150)]  # ceil(100.3), ceil(150.3) - 1
    assert changed_runs(out, ideal, 0)[0] == (102, 150)  # (sample 101 holds its own value)
    assert windows(events, 'o') == changed_runs(out, ideal, 1) == [(200, 200)]
    assert windows(events, 'd') == [(300, 349)]  # the whole messages dropped
    late = [e for e in events if e.name == 'late']
    assert [(e.edge, e.index) for e in late] == [('start', 900)]  # until cleared
    assert instrument.take_events() == []  # taken once
    assert instrument.fault_states() == {'armed': [], 'in_force': ['late'],
                                         'finished': ['s', 'o', 'd']}
    assert instrument.clear_fault('late') and not instrument.clear_fault('late')
    assert [(e.edge, e.index) for e in instrument.take_events()] == [('end', 999)]


def test_an_end_on_a_chunk_boundary_is_reported_with_that_chunk():
    faults = parse_faults('[{name: g, channel: both, kind: gain, value: 2, start: 0.1, '
                          'duration: 0.1}]')
    instrument = Instrument(TransducerSettings(), FS, faults)
    ideal = np.ones((100, 2))
    instrument.process(100, ideal)
    assert [(e.edge, e.index, e.channel, e.kind) for e in instrument.take_events()] == [
        ('start', 100, 'both', 'gain'), ('end', 199, 'both', 'gain')]


def test_add_and_clear_one_fault_by_name():
    instrument = Instrument(TransducerSettings(), FS)
    ideal = np.ones((100, 2))
    instrument.process(0, ideal)
    instrument.add_fault(parse_faults('[{name: n, channel: p2, kind: nan}]', 0.15)[0])
    with pytest.raises(ParameterError, match="'name'.*'n'"):
        instrument.add_fault(parse_faults('[{name: n, channel: p1, kind: nan}]')[0])
    assert instrument.fault_states()['armed'] == ['n']
    out = instrument.process(100, ideal)
    assert np.isnan(out[50:, 1]).all() and not np.isnan(out[:50]).any()
    assert instrument.clear_fault('n')
    assert not np.isnan(instrument.process(200, ideal)).any()
    assert [(e.edge, e.index) for e in instrument.take_events()] == [('start', 150),
                                                                     ('end', 199)]
    assert instrument.fault_states() == {'armed': [], 'in_force': [], 'finished': []}


def test_replacing_the_list_ends_the_faults_acting():
    instrument = Instrument(TransducerSettings(), FS,
                            parse_faults('[{channel: p1, kind: offset, value: 1}]'))
    ideal = np.ones((100, 2))
    instrument.process(0, ideal)
    instrument.schedule(130, faults=())
    instrument.process(100, ideal)
    assert [(e.name, e.edge, e.index) for e in instrument.take_events()] == [
        ('offset-0', 'start', 0), ('offset-0', 'end', 129)]


def test_events_not_taken_are_bounded_and_the_loss_counted():
    from igp_sim.instrument.instrument import MAX_EVENTS

    faults = parse_faults('[{channel: p1, kind: offset, value: 1, period: 0.002, duty: 0.5}]')
    instrument = Instrument(TransducerSettings(), FS, faults)
    ideal = np.zeros((1000, 2))
    for first in range(0, 12_000 * 2, 1000):  # 12 000 on-times: 24 000 events
        instrument.process(first, ideal)
    events = instrument.take_events()
    assert len(events) == MAX_EVENTS and instrument.events_lost == 24_000 - MAX_EVENTS
    assert events[-1].edge == 'end' and events[-1].index == 23_999 - 1  # the newest kept


@pytest.mark.parametrize('text, field', [
    ('[{name: {a: 1}, channel: p1, kind: nan}]', "'name': invalid value a mapping of 1 keys"),
    ('[{channel: p1, kind: nan, trigger: [p1]}]', "'trigger': invalid value a list of 1"),
    ('[{channel: p1, kind: nan, trigger: p1, above: .inf}]', "'above': invalid value inf"),
    ('[{channel: p1, kind: nan, period: 1.0e-9, duty: 0.5}]', "'period'"),
    ('[{channel: p1, kind: offset, value: 1, rate: 0, length: 1}]', "'rate'"),
    ('[{channel: p1, kind: offset, value: 1, ramp: -1}]', "'ramp'"),
    ('[{channel: t, kind: nan}]', "'channel': invalid value 't'; valid: one of p1, p2, both"),
    ('[{channel: p1, kind: freeze}]', "valid: one of t, angle, both"),
    ('[{channel: angle, kind: freeze, value: 3}]', "'value'"),
])
def test_hostile_when_fields_are_refused_by_name(text, field):
    with pytest.raises(ParameterError, match='entry 0') as info:
        parse_faults(text)
    assert field in str(info.value), str(info.value)
