"""When a fault acts, without ROS: triggers (a channel's level, the drive angle, a mesh-cycle
count, an external call), on/off periods, random bursts and ramped onsets, each against an
independent statement of its semantics (index arithmetic, numpy's unwrap, a sample-by-sample
loop of the burst rule, scipy's trapezoid integral), the same whatever the chunking."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import cumulative_trapezoid

from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.activity import name_id
from igp_sim.instrument.noise import stream_id, uniform
from igp_sim.parameters import ParameterError

FS = 1000.0
CHUNKINGS = ([100], [1, 7, 333, 50])
IDEAL = TransducerSettings()


def run(text: str, ideal: np.ndarray, sizes: list[int], clock: np.ndarray | None = None,
        settings: TransducerSettings = IDEAL, teeth: int | None = None,
        calls: dict[int, str] | None = None) -> tuple[np.ndarray, Instrument]:
    """Process ``ideal`` in chunks of ``sizes`` (repeated); ``calls``: external triggers
    fired just before the chunk that starts at that index."""
    instrument = Instrument(settings, FS, parse_faults(text), teeth=teeth)
    out, k, i = [], 0, 0
    clock = None if clock is None else clock.copy()
    while k < len(ideal):
        n = min(sizes[i % len(sizes)], len(ideal) - k)
        if calls and k in calls:
            assert instrument.trigger(calls[k])
        out.append(instrument.process(k, ideal[k:k + n],
                                      None if clock is None else clock[k:k + n]))
        instrument.message_fate(k, n)
        k, i = k + n, i + 1
    return np.concatenate(out), instrument


def on_samples(out: np.ndarray, ideal: np.ndarray, channel: int) -> np.ndarray:
    return np.flatnonzero(out[:, channel] != ideal[:, channel])


def test_a_level_trigger_starts_the_fault_on_the_first_sample_above_it():
    t = np.arange(3000) / FS
    p1 = 40e6 * t * np.sin(2 * np.pi * 7 * t) ** 2  # crosses 30 MPa first near t = 0.78 s
    ideal = np.column_stack([p1, np.zeros_like(p1)])
    text = ('[{name: hi, channel: p1, kind: stuck, trigger: p1, above: 30e6, duration: 0.2}, '
            '{name: lo, channel: p2, kind: offset, value: 1, trigger: p1, below: 1e5, '
            'start: 1.0, duration: 0.003}]')
    results = [run(text, ideal, sizes) for sizes in CHUNKINGS]
    np.testing.assert_array_equal(results[0][0], results[1][0])  # bit for bit
    out, instrument = results[0]
    k = int(np.flatnonzero(p1 > 30e6)[0])
    assert np.all(out[k:k + 200, 0] == p1[k]) and np.array_equal(out[k + 200:, 0],
                                                                 p1[k + 200:])
    assert np.array_equal(out[:k, 0], p1[:k])
    low = 1000 + int(np.flatnonzero(p1[1000:] < 1e5)[0])  # armed from start = 1.0 s
    assert on_samples(out, ideal, 1).tolist() == [low, low + 1, low + 2]
    events = [(e.name, e.edge, e.index) for e in instrument.take_events()]
    assert events == [('hi', 'start', k), ('hi', 'end', k + 199), ('lo', 'start', low),
                      ('lo', 'end', low + 2)]


def test_angle_and_mesh_triggers_watch_the_drive_angle():
    n = 4000
    speed = 2 * np.pi * 3.3  # rad/s
    turned = speed * np.arange(n) / FS
    clock = np.column_stack([np.arange(n) / FS, np.mod(turned + 1.0, 2 * np.pi)])
    ideal = np.ones((n, 2))
    text = ('[{name: a, channel: p1, kind: nan, trigger: angle, above: 3.0, start: 0.5, '
            'duration: 0.01}, {name: m, channel: p2, kind: nan, trigger: mesh, above: 100, '
            'start: 0.2}]')
    results = [run(text, ideal, sizes, clock, teeth=13) for sizes in CHUNKINGS]
    np.testing.assert_array_equal(results[0][0], results[1][0])
    out = results[0][0]
    a = 500 + int(np.flatnonzero(clock[500:, 1] > 3.0)[0])
    assert np.flatnonzero(np.isnan(out[:, 0])).tolist() == list(range(a, a + 10))
    unwrapped = np.unwrap(clock[:, 1])
    mesh = (unwrapped - unwrapped[200]) * 13 / (2 * np.pi)
    m = 200 + int(np.flatnonzero(mesh[200:] > 100)[0])
    assert np.flatnonzero(np.isnan(out[:, 1]))[0] == m and np.isnan(out[m:, 1]).all()
    with pytest.raises(ParameterError, match="'trigger'.*'mesh'.*teeth"):
        Instrument(TransducerSettings(), FS, parse_faults(text))


def test_an_external_trigger_starts_at_the_next_chunk_and_fires_once():
    ideal = np.ones((1000, 2))
    text = ('[{name: x, channel: p1, kind: offset, value: 5, trigger: external, '
            'duration: 0.05}, {name: y, channel: p2, kind: nan, trigger: external, '
            'start: 0.8}]')
    out, instrument = run(text, ideal, [100], calls={300: 'x', 500: 'y'})
    assert on_samples(out, ideal, 0).tolist() == list(range(300, 350))
    assert np.flatnonzero(np.isnan(out[:, 1]))[0] == 800  # called before its start: at it
    assert not instrument.trigger('x') and not instrument.trigger('nobody')
    assert instrument.fault_states() == {'armed': [], 'in_force': ['y'], 'finished': ['x']}


def test_an_on_off_fault_follows_its_period_and_duty():
    ideal = np.zeros((2000, 2))
    text = ('[{name: flaky, channel: p2, kind: offset, value: 1, start: 0.1, duration: 1.0, '
            'period: 0.05, duty: 0.3}]')
    results = [run(text, ideal, sizes) for sizes in CHUNKINGS]
    np.testing.assert_array_equal(results[0][0], results[1][0])
    out, instrument = results[0]
    k = np.arange(2000)
    expected = (k >= 100) & (k < 1100) & ((k - 100) % 50 < 15)
    np.testing.assert_array_equal(out[:, 1] == 1, expected)
    events = instrument.take_events()
    starts = [e.index for e in events if e.edge == 'start']
    ends = [e.index for e in events if e.edge == 'end']
    assert starts == list(range(100, 1100, 50)) and ends == [s + 14 for s in starts]


def bursts_reference(name: str, seed: int, k0: int, k1: int, rate: float, length: float
                     ) -> np.ndarray:
    """The burst rule of activity.py's docstring, sample by sample."""
    key = name_id(name)
    u1 = uniform(seed, stream_id(3, key), 0, k1)
    u2 = uniform(seed, stream_id(4, key), 0, k1)
    m = length * FS
    on = np.zeros(k1, dtype=bool)
    k = k0
    while k < k1:
        if u1[k] < rate / FS:
            size = 1 + math.floor(math.log(u2[k]) / math.log(1 - 1 / m))
            on[k:k + size] = True
            k += size + 1
        else:
            k += 1
    return on


def test_random_bursts_follow_their_rule_rate_and_length():
    n = 60_000
    ideal = np.zeros((n, 2))
    text = ('[{name: b, channel: p1, kind: offset, value: 1, start: 0.5, rate: 20, '
            'length: 0.01}]')
    settings = TransducerSettings(seed=4)
    out, instrument = run(text, ideal, [100], settings=settings)
    grouped, _ = run(text, ideal[:10_000], CHUNKINGS[1], settings=settings)
    np.testing.assert_array_equal(grouped, out[:10_000])  # whatever the chunking
    on = out[:, 0] == 1
    np.testing.assert_array_equal(on, bursts_reference('b', 4, 500, n, 20, 0.01))
    events = instrument.take_events()
    starts = np.array([e.index for e in events if e.edge == 'start'])
    ends = np.array([e.index for e in events if e.edge == 'end'])
    lengths = (ends - starts[:len(ends)] + 1) / FS
    gaps = (starts[1:] - ends[:len(starts) - 1] - 1) / FS
    assert np.mean(lengths) == pytest.approx(0.01, rel=0.1)
    assert np.mean(gaps) == pytest.approx(1 / 20, rel=0.1)
    other, _ = run(text, ideal, [100], settings=TransducerSettings(seed=5))
    assert not np.array_equal(other, out)


def test_ramped_offset_and_drift_reach_their_value_over_the_ramp():
    n = 1000
    ideal = np.zeros((n, 2))
    text = ('[{channel: p1, kind: offset, value: 1e5, start: 0.1, ramp: 0.2}, '
            '{channel: p2, kind: drift, value: 1e6, start: 0.1, ramp: 0.3}]')
    out, _ = run(text, ideal, [64])
    t = np.arange(n) / FS
    tau = np.clip(t - 0.1, 0, None)
    np.testing.assert_allclose(out[:, 0], 1e5 * np.minimum(1, tau / 0.2), rtol=1e-12,
                               atol=1e-9)
    rate = 1e6 * np.minimum(1, tau / 0.3) * (t >= 0.1)
    integral = cumulative_trapezoid(rate, t, initial=0)  # exact: knots on the grid
    np.testing.assert_allclose(out[:, 1], integral, rtol=1e-9, atol=1e-6)


@pytest.mark.parametrize('text, field, allowed', [
    ('[{channel: p1, kind: nan, trigger: p3}]', 'trigger', 'one of p1, p2'),
    ('[{channel: p1, kind: nan, above: 3}]', 'above', 'only with trigger'),
    ('[{channel: p1, kind: nan, trigger: angle, above: 7}]', 'above', '[0, 6.28319)'),
    ('[{channel: p1, kind: nan, trigger: mesh, below: 7}]', 'below', 'only grows'),
    ('[{channel: p1, kind: nan, period: 0.0001, duty: 0.5}]', 'period', '[0.001, '),
    ('[{channel: p1, kind: nan, period: 0.1, duty: 1}]', 'duty', '(0, 1)'),
    ('[{channel: p1, kind: nan, period: 0.1, duty: 0.5, length: 1, rate: 1}]', 'period',
     'no period'),
    ('[{channel: p1, kind: spike, value: 1, length: 1}]', 'length', 'omitted for spike'),
    ('[{channel: p1, kind: nan, rate: 1}]', 'rate', 'only spike'),
    ('[{channel: p1, kind: stuck, ramp: 1}]', 'ramp', 'only offset'),
    ('[{channel: p1, kind: offset, value: 1, ramp: 0}]', 'ramp', '(0, '),
])
def test_refusals_name_the_field_the_value_and_what_is_allowed(text, field, allowed):
    with pytest.raises(ParameterError) as info:
        parse_faults(text)
    message = str(info.value)
    assert 'entry 0' in message and f"'{field}'" in message and allowed in message, message


@pytest.mark.parametrize('text, field', [
    ('[{channel: p1, kind: nan, trigger: p1}]', "'above' or 'below'"),
    ('[{channel: p1, kind: nan, trigger: p1, above: 1, below: 0}]', "'above' or 'below'"),
    ('[{channel: p1, kind: nan, period: 0.1}]', "'duty' is missing"),
    ('[{channel: p1, kind: nan, length: 0.1}]', "'rate' is missing"),
])
def test_a_missing_partner_field_is_named(text, field):
    with pytest.raises(ParameterError, match=field):
        parse_faults(text)


def test_the_trigger_campaign_passes_the_gate_and_triggers_on_its_first_sample(model):
    """config/trigger_campaign.yaml (docs/pump_node.md's worked campaign): accepted whole by
    the node's gate, and its p1 stuck starts on the first sample above 30 MPa after t = 1 s
    of a real stream (1500 rpm, 20 kHz, 200-sample messages)."""
    from pathlib import Path

    from igp_sim.core.stream import PressureStream
    from igp_sim.nodes.gate import ParameterGate
    from igp_sim.nodes.pump_node import ALL_PARAMETERS
    from igp_sim.parameters import load_yaml

    values = load_yaml(Path(__file__).resolve().parent.parent / 'config' /
                       'trigger_campaign.yaml')
    defaults = {row.name: row.kind(row.default) for row in ALL_PARAMETERS}
    assert ParameterGate({**defaults, **values}).problems() == []
    settings = TransducerSettings.from_parameters(values)
    assert settings.channel(1).bandwidth == 1500.0 and settings.channel(0).bandwidth == 5000.0
    rate, n = 20_000.0, 200
    instrument = Instrument(settings, rate, parse_faults(values['faults']), teeth=13)
    chunk = PressureStream(model, rate).advance(int(1.1 * rate), 157.08, 0.0, 1e7)
    ideal = np.column_stack([chunk.p1, chunk.p2])
    out = np.concatenate([instrument.process(k, ideal[k:k + n])
                          for k in range(0, len(ideal), n)])
    first = 20_000 + int(np.flatnonzero(ideal[20_000:, 0] > 3e7)[0])
    assert np.all(out[first:, 0] == out[first, 0]) and out[first - 1, 0] != out[first, 0]
    assert [(e.name, e.edge, e.index) for e in instrument.take_events()] == [
        ('stuck-high', 'start', first)]
