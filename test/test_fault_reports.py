"""What the bench reports of its faults, without ROS: faults shorter than the diagnostics
period are reported by the next status (not only those in force at it), and ``--help`` lists
the kinds, fields and limits."""

from __future__ import annotations

import numpy as np

from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.faults import KINDS, MAX_ENTRIES

RATE = 1000.0


def test_a_fault_over_before_the_status_is_reported_by_it():
    faults = parse_faults('[{channel: p2, kind: saturate, start: 0.2, duration: 0.2}, '
                          '{kind: dropout, start: 0.5, duration: 0.05}, '
                          '{channel: p1, kind: offset, value: 1.0, start: 5.0}]')
    instrument = Instrument(TransducerSettings(range_max=1e8), RATE, faults)
    ideal = np.ones((100, 2))
    for first in range(0, 1000, 100):  # one second of 0.1 s messages
        instrument.process(first, ideal)
        instrument.message_fate(first, 100)
    assert instrument.active(1.0) == []  # nothing in force at the status
    assert instrument.take_seen() == ['dropout', 'saturate:p2']  # but both acted
    assert instrument.take_seen() == []  # reported once
    instrument.process(5000, ideal)
    assert instrument.take_seen() == ['offset:p1']


def test_help_lists_the_fault_kinds_fields_and_limits():
    from igp_sim.nodes.pump_node import help_text

    text = help_text()
    for kind in KINDS:
        assert f'  {kind} ' in text
    assert 'channel: p1|p2|both' in text and f'{MAX_ENTRIES} entries' in text
