"""The ``faults`` parameter edited one entry at a time (what ``~/add_fault`` and
``~/clear_fault`` set), without ROS: names written out so that clearing one entry renames no
other, the entries otherwise as given, and every refusal of a parameter set."""

from __future__ import annotations

import pytest

from igp_sim.instrument.faults import MAX_TEXT, parse_faults
from igp_sim.nodes.fault_list import with_entry, without
from igp_sim.parameters import ParameterError

LIST = '[{channel: p1, kind: stuck, start: 1.0, duration: 1.0}, {kind: dropout, start: 6.0}]'


def test_add_then_clear_keeps_every_other_fault_as_it_was():
    text, name = with_entry(LIST, '{channel: p2, kind: offset, value: 1.0e5}')
    assert name == 'offset-2'
    before = parse_faults(text, now=3.0)
    assert [f.name for f in before] == ['stuck-0', 'dropout-1', 'offset-2']
    assert before[2].start == 3.0  # no start given: it starts when the list is (re)applied
    after = parse_faults(without(text, 'stuck-0'), now=3.0)
    assert [f.name for f in after] == ['dropout-1', 'offset-2']  # not renamed by position
    for old, new in zip(before[1:], after, strict=True):
        assert (old.kind, old.channels, old.start, old.end, old.value) == \
            (new.kind, new.channels, new.start, new.end, new.value)
    assert parse_faults(without(with_entry('[]', '{name: a, kind: dropout}')[0], 'a')) == ()


@pytest.mark.parametrize('entry, says', [
    ('{name: stuck-0, channel: p1, kind: nan}', 'a name no other fault has'),
    ('[{kind: dropout}]', 'one YAML mapping'),
    ('{kind: dropout', 'not valid YAML'),
    ('{kind: dropout, start: [1, 2]}', 'a scalar'),
    ('{kind: wobble}', "'kind'"),
    ('{kind: dropout, name: "' + 'x' * MAX_TEXT + '"}', 'characters'),
])
def test_a_bad_entry_is_refused_with_what_is_wrong(entry, says):
    with pytest.raises(ParameterError, match=says):
        with_entry(LIST, entry)


def test_clearing_an_unknown_name_lists_the_names():
    with pytest.raises(ParameterError, match='no fault named .nobody.; faults listed: '
                                             'stuck-0, dropout-1'):
        without(LIST, 'nobody')
