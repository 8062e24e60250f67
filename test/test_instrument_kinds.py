"""The fault kinds a real sensor shows beyond the basic ones, without ROS: a wire break, a
frozen t/angle channel, a drifting noise floor and a step of the sensitivity, each against an
independent statement (scipy's filter, index arithmetic, the noise's statistics); and the
processing cost rule for them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter, lfilter_zi

from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.instrument.faults import MAX_COST, check_cost, check_saturation, cost
from igp_sim.parameters import ParameterError

FS = 1000.0


def process(text: str, ideal: np.ndarray, settings: TransducerSettings,
            clock: np.ndarray | None = None, n: int = 64) -> tuple[np.ndarray, Instrument]:
    instrument = Instrument(settings, FS, parse_faults(text))
    out = [instrument.process(k, ideal[k:k + n], None if clock is None else clock[k:k + n])
           for k in range(0, len(ideal), n)]
    return np.concatenate(out), instrument


def test_a_wire_break_reads_the_range_minimum_or_its_value():
    settings = TransducerSettings(range_min=-1e5, range_max=1e8, noise=1e3, seed=2)
    ideal = np.full((500, 2), 5e6)
    out, _ = process('[{channel: p1, kind: wire_break, start: 0.1, duration: 0.1}, '
                     '{channel: p2, kind: wire_break, value: 0, start: 0.3}]', ideal, settings)
    k = np.arange(500)
    assert np.array_equal(out[:, 0] == -1e5, (k >= 100) & (k < 200))
    assert np.array_equal(out[:, 1] == 0.0, k >= 300)
    with pytest.raises(ParameterError, match='wire_break.*sensor_range_min, which is not set'):
        check_saturation(parse_faults('[{channel: p2, kind: wire_break}]'),
                         TransducerSettings())
    check_saturation(parse_faults('[{channel: p2, kind: wire_break, value: 0}]'),
                     TransducerSettings())  # a value of its own needs no range


def test_a_frozen_clock_holds_t_and_angle_of_its_first_sample_on_each_on_time():
    n = 400
    clock = np.column_stack([np.arange(n) / FS, np.mod(np.arange(n) * 0.05, 2 * math.pi)])
    ideal = np.ones((n, 2))
    text = ('[{name: enc, channel: angle, kind: freeze, start: 0.1, duration: 0.2, '
            'period: 0.05, duty: 0.4}, {channel: t, kind: freeze, start: 0.35}]')
    frozen = clock.copy()
    out, instrument = process(text, ideal, TransducerSettings(), frozen)
    assert np.array_equal(out, ideal)  # the pressures are not touched
    k = np.arange(n)
    on = (k >= 100) & (k < 300) & ((k - 100) % 50 < 20)
    held = 100 + (k - 100) // 50 * 50  # the first sample of each on-time
    expected = np.where(on, clock[np.minimum(held, n - 1), 1], clock[:, 1])
    np.testing.assert_array_equal(frozen[:, 1], expected)
    np.testing.assert_array_equal(frozen[:, 0], np.where(k >= 350, clock[350, 0], clock[:, 0]))
    events = instrument.take_events()
    assert {e.channel for e in events} == {'angle', 't'}
    assert [e.index for e in events if e.name == 'enc'][:4] == [100, 119, 150, 169]


def test_a_drifting_noise_floor_grows_as_its_rate_times_the_time():
    n = 40_000
    ideal = np.zeros((n, 2))
    out, _ = process('[{channel: p2, kind: noise_drift, value: 1e3, start: 2.0}]', ideal,
                     TransducerSettings(seed=9), n=1000)
    t = np.arange(n) / FS
    assert np.array_equal(out[:, 0], ideal[:, 0]) and not out[t < 2.0, 1].any()
    scaled = out[t > 2.0, 1] / (1e3 * (t[t > 2.0] - 2.0))  # standard normal if right
    assert np.std(scaled) == pytest.approx(1.0, rel=0.02)
    assert abs(np.mean(scaled)) < 4 / math.sqrt(len(scaled))
    assert np.mean(np.abs(scaled) > 1) == pytest.approx(0.3173, abs=0.01)
    late = out[t > 30.0, 1]
    early = out[(t > 3.0) & (t < 5.0), 1]
    assert np.std(late) > 5 * np.std(early)


def test_a_gain_step_scales_the_sensitivity_and_keeps_the_zero_offset():
    settings = TransducerSettings(bandwidth=100.0, gain=1.05, offset=3e4)
    t = np.arange(1000) / FS
    ideal = np.column_stack([1e7 + 2e6 * np.sin(2 * np.pi * 5 * t), np.full(1000, 1e6)])
    out, _ = process('[{channel: both, kind: gain_step, value: 0.8, start: 0.4}]', ideal,
                     settings)
    wn = 2 * math.pi * 100.0
    b, a, _ = cont2discrete(([wn * wn], [1.0, 2 * settings.damping * wn, wn * wn]), 1 / FS,
                            'zoh')
    b = b.ravel()
    for c in (0, 1):
        y, _ = lfilter(b, a, ideal[:, c], zi=lfilter_zi(b, a) * ideal[0, c])
        expected = np.where(t >= 0.4, 1.05 * 0.8 * y, 1.05 * y) + 3e4
        np.testing.assert_allclose(out[:, c], expected, rtol=1e-12)
    ramped, _ = process('[{channel: p2, kind: gain_step, value: 0.5, start: 0.2, ramp: 0.4}]',
                        np.full((1000, 2), 1e6), TransducerSettings(offset=3e4))
    factor = 1 - 0.5 * np.clip((t - 0.2) / 0.4, 0, 1)
    np.testing.assert_allclose(ramped[:, 1], np.where(t >= 0.2, 1e6 * factor, 1e6) + 3e4,
                               rtol=1e-12)


def test_every_kind_is_listed_once_with_what_it_does():
    from igp_sim.instrument.faults import CLOCK_KINDS, EFFECTS, KINDS, MESSAGE_KINDS, SIGNAL_KINDS

    assert sorted(KINDS) == sorted(SIGNAL_KINDS + CLOCK_KINDS + MESSAGE_KINDS)
    assert set(EFFECTS) == set(KINDS)


def test_the_cost_rule_counts_the_new_kinds_and_schedules():
    rate, messages = 100_000.0, 1000.0
    plain = cost(parse_faults('[{channel: both, kind: offset, value: 1}]'), rate, messages)
    for extra in ('trigger: p1, above: 1', 'period: 0.01, duty: 0.5', 'rate: 5, length: 0.1',
                  'ramp: 1'):
        text = f'[{{channel: both, kind: offset, value: 1, {extra}}}]'
        assert cost(parse_faults(text), rate, messages) > plain, extra
    drifting = parse_faults('[{channel: both, kind: noise_drift, value: 1}]')
    assert cost(drifting, rate, messages) > cost(parse_faults(
        '[{channel: both, kind: wire_break, value: 0}]'), rate, messages)
    flickers = ', '.join(f'{{channel: p1, kind: nan, period: 0.001, duty: 0.5, name: f{i}}}'
                         for i in range(10))
    faults = parse_faults(f'[{flickers}]')
    assert cost(faults, 20_000.0, 100.0) > MAX_COST  # 20 000 events/s: refused
    with pytest.raises(ParameterError, match='% of a core'):
        check_cost(faults, 20_000.0, 100.0)
    check_cost(faults[:1], 20_000.0, 100.0)  # one alone is fine
