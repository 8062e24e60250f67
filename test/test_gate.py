"""What a client can send the bench, checked without ROS: the fault list's limits (size,
nesting, YAML aliases, cost), refusals that never echo the input, the checks across
parameters, and every start-up problem listed at once."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import yaml

from igp_sim.instrument import faults as faults_module
from igp_sim.instrument.faults import MAX_ENTRIES, MAX_TEXT, cost, parse_faults
from igp_sim.nodes.gate import ParameterGate
from igp_sim.nodes.pump_node import ALL_PARAMETERS
from igp_sim.parameters import ParameterError

DEFAULTS = {row.name: row.kind(row.default) for row in ALL_PARAMETERS}
CAMPAIGN = Path(__file__).resolve().parent.parent / 'config' / 'fault_campaign.yaml'

BOMB = ('[{channel: p1, kind: offset, value: [&l0 [lol,lol,lol,lol,lol,lol,lol,lol,lol,lol], '
        + ', '.join(f'&l{i} [' + ','.join([f'*l{i - 1}'] * 10) + ']' for i in range(1, 9))
        + ']}]')


def refusal(text: str, **more) -> str:
    started = time.perf_counter()
    with pytest.raises(ParameterError) as info:
        ParameterGate(DEFAULTS).check({'faults': text, **more})
    elapsed = time.perf_counter() - started
    # (a bound for a loaded test machine; benchmarks/reliability_campaign.py measures them:
    # milliseconds, where the unbounded parser took seconds or never returned)
    assert elapsed < 0.5, f'{elapsed:.3f} s to refuse'
    return str(info.value)


@pytest.mark.parametrize('text, reason', [
    ('[' * 10000 + ']' * 10000, 'characters, more than the 8192 allowed'),
    ('[' * 4000 + ']' * 4000, 'nest'),
    ('{a: ' * 1500 + '1' + '}' * 1500, 'nest'),
    (BOMB, "field 'value': invalid value a list of 9 items"),
    ('[{channel: p1, kind: ' + 'x' * 10_000_000 + '}]', 'more than the 8192 allowed'),
    ('[{channel: p1, kind: ' + 'x' * 8000 + '}]', "field 'kind': invalid value 'xxx"),
    ('[' + ', '.join(['{channel: p1, kind: stuck}'] * 3000) + ']', 'more than the 8192'),
    ('[' + ', '.join(['{kind: nan, channel: p1}'] * (MAX_ENTRIES + 1)) + ']',
     f'{MAX_ENTRIES + 1} entries, more than the {MAX_ENTRIES} allowed'),
    ('[{channel: [1, 2], kind: stuck}]', "field 'channel': invalid value a list of 2 items"),
    ('[{channel: p1, kind: {a: 1}}]', "field 'kind': invalid value a mapping of 1 keys"),
    ('[{? [a, b] : 1}]', 'not valid YAML'),
    ('[{channel: p1, kind: stuck, 5: 1}]', 'unknown field 5'),
    ('!!python/object:os.system {}', 'not valid YAML'),
])
def test_hostile_fault_lists_are_refused_fast_with_a_short_reason(text, reason):
    message = refusal(text)
    assert reason in message and message.startswith('parameter faults')
    assert len(message) < 300, message


def test_the_largest_lists_accepted_parse_in_milliseconds_and_once():
    entries = ['{channel: p1, kind: offset, value: 1.5e4, start: 2.0, duration: 1.0}'] * 64
    text = '[' + ', '.join(entries) + ']'
    assert len(text) <= MAX_TEXT
    started = time.perf_counter()
    assert len(parse_faults(text, 0.0)) == MAX_ENTRIES
    assert time.perf_counter() - started < 0.5
    # parsed once per text: a second use (the node's apply, every restart) does not parse
    calls = []
    original = faults_module._load
    faults_module._load = lambda t: calls.append(t) or original(t)
    try:
        later = parse_faults(text, 5.0)
    finally:
        faults_module._load = original
    assert calls == [] and later[0].start == 2.0
    assert parse_faults('[{channel: p1, kind: nan}]', 7.5)[0].start == 7.5  # now, per call


def test_a_list_that_would_fall_behind_the_clock_is_refused_with_its_cost():
    spikes = '[' + ', '.join(['{channel: both, kind: spike, value: 1, rate: 1e6}'] * 64) + ']'
    message = refusal(spikes)
    assert '% of a core at 20000 samples/s' in message and 'fewer entries' in message
    # the same list at a lower sample rate is within the budget
    low = {**DEFAULTS, 'sample_rate': 1000.0, 'publish_rate': 10.0}
    assert ParameterGate(low).check({'faults': spikes})
    # so is every shipped campaign at the defaults, and the cost grows with the sample rate
    campaign = yaml.safe_load(CAMPAIGN.read_text())['/**']['ros__parameters']
    gate = ParameterGate({**DEFAULTS, **campaign})
    assert gate.problems() == []
    listed = parse_faults(campaign['faults'])
    assert cost(listed, 40_000.0, 100.0) > cost(listed, 20_000.0, 100.0)


def test_saturate_needs_a_range_to_saturate_at():
    assert 'sensor_range_max, which is not set' in refusal(
        '[{channel: p1, kind: saturate}]')
    assert 'sensor_range_min, which is not set' in refusal(
        '[{channel: p1, kind: saturate, value: -1}]', sensor_range_max=1e8)
    gate = ParameterGate(DEFAULTS)
    ok = gate.check({'faults': '[{channel: p1, kind: saturate}]', 'sensor_range_max': 1e8})
    gate.commit(ok)
    with pytest.raises(ParameterError, match='sensor_range_max, which is not set'):
        gate.check({'sensor_range_max': 1e12})  # the range taken away under the fault


def test_checks_across_parameters():
    gate = ParameterGate(DEFAULTS)
    with pytest.raises(ParameterError, match='minimum must be below the maximum'):
        gate.check({'sensor_range_min': 5.0, 'sensor_range_max': 1.0})
    with pytest.raises(ParameterError, match='negative only with allow_reverse true|negative'):
        gate.check({'speed': -10.0})
    gate.commit(gate.check({'allow_reverse': True, 'speed': -10.0}))
    with pytest.raises(ParameterError, match='cannot set allow_reverse false'):
        gate.check({'allow_reverse': False})
    assert gate.input('speed', -5.0) == -5.0
    with pytest.raises(ParameterError, match="'hardware_id': 300 characters"):
        gate.check({'hardware_id': 'x' * 300})
    with pytest.raises(ParameterError, match='not a number'):
        gate.input('outlet_pressure', 'high')


def test_every_start_up_problem_is_listed_at_once():
    values = {**DEFAULTS, 'sensor_range_min': 5.0, 'sensor_range_max': 1.0,
              'speed': 5000.0, 'sensor_noise': -1.0, 'faults': '[{kind: x}]'}
    problems = ParameterGate(values).problems()
    text = ' | '.join(problems)
    assert "'speed': invalid value 5000.0" in text
    assert "'sensor_noise': invalid value -1.0" in text
    assert "field 'kind': invalid value 'x'" in text
    assert 'the minimum must be below the maximum' in text
    assert len(problems) == 4


def test_warnings_a_client_provokes_are_throttled_per_kind():
    """Two /clock publishers make a restart per tick (70 in 3 s): one warning per kind and
    interval, the next one saying how many were held back; another kind is not held back."""
    from igp_sim.nodes.throttle import WarningThrottle, kind_of

    now = [0.0]
    logged: list[str] = []
    throttle = WarningThrottle(logged.append, 2.0, clock=lambda: now[0])
    for i in range(70):
        now[0] = i * 3.0 / 70
        reason = f'the clock jumped back by {0.5 + i:.6f} s'
        throttle.warn(kind_of(reason), reason)
        if i == 35:
            throttle.warn(kind_of('the clock switched to system time'), 'switched')
    assert kind_of('the clock jumped back by 1.5 s') == kind_of('the clock jumped back by 2e3 s')
    assert len(logged) == 3 and logged[1] == 'switched'
    assert logged[0].startswith('the clock jumped back by 0.5')
    assert logged[2].endswith('(46 more like it since the last warning)')


def test_a_refused_value_is_quoted_short():
    gate = ParameterGate(DEFAULTS)
    with pytest.raises(ParameterError) as info:
        gate.check({'sample_rate': 'x' * 10**6})
    assert len(str(info.value)) < 300 and '(1000002 characters)' in str(info.value)
