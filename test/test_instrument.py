"""The bench instrument without ROS: transducer model, noise, fault list and faults."""

import math

import numpy as np
import pytest

from igp_sim.instrument import Instrument, Transducer, TransducerSettings, parse_faults
from igp_sim.instrument.noise import standard_normal
from igp_sim.parameters import ParameterError, spec

FS = 20_000.0


def ramp(n: int, first: int = 0) -> np.ndarray:
    """An ideal p1/p2 pair: p1 a ramp of 1e6 Pa/s, p2 a 50 Hz sine of 1 MPa."""
    t = np.arange(first, first + n) / FS
    return np.column_stack([1e6 * t, 1e6 * np.sin(2 * np.pi * 50 * t)])


def run(instrument: Instrument, ideal: np.ndarray, sizes: list[int]) -> np.ndarray:
    """Process ``ideal`` in chunks of ``sizes`` (repeated), as messages would arrive."""
    out, k, i = [], 0, 0
    while k < len(ideal):
        n = min(sizes[i % len(sizes)], len(ideal) - k)
        out.append(instrument.process(k, ideal[k:k + n]))
        k, i = k + n, i + 1
    return np.concatenate(out)


def test_defaults_are_ideal():
    instrument = Instrument(TransducerSettings(), FS)
    ideal = ramp(1000)
    assert instrument.ideal
    assert np.array_equal(instrument.process(0, ideal), ideal)
    # the table's defaults are the ideal settings
    assert TransducerSettings.from_parameters({}) == TransducerSettings()
    assert spec('sensor_bandwidth').default == 0.0 and spec('faults').default == '[]'


def test_noise_rms_mean_and_independence_of_grouping():
    settings = TransducerSettings(noise=1e5, seed=7)
    ideal = ramp(20_000)
    a = run(Instrument(settings, FS), ideal, [200])
    b = run(Instrument(settings, FS), ideal, [1, 333, 7000])
    assert np.array_equal(a, b)  # a function of seed and sample index only
    error = a - ideal
    for c in (0, 1):
        assert np.sqrt(np.mean(error[:, c] ** 2)) == pytest.approx(1e5, rel=0.03)
        assert abs(np.mean(error[:, c])) < 4 * 1e5 / np.sqrt(20_000)
    assert abs(np.corrcoef(error[:, 0], error[:, 1])[0, 1]) < 0.05  # channels independent
    other = run(Instrument(TransducerSettings(noise=1e5, seed=8), FS), ideal, [200])
    assert not np.array_equal(other, a)
    # a normal distribution: ~31.7 % beyond one sigma
    assert np.mean(np.abs(error) > 1e5) == pytest.approx(0.317, abs=0.02)


def test_normal_deviates_are_a_function_of_the_index():
    whole = standard_normal(3, 5, 0, 1000)
    assert np.array_equal(whole[400:600], standard_normal(3, 5, 400, 200))


@pytest.mark.parametrize('zeta', [0.3, 1 / math.sqrt(2), 1.0, 2.0])
def test_step_response_matches_the_analytic_second_order_response(zeta):
    fn = 500.0
    tr = Transducer(TransducerSettings(bandwidth=fn, damping=zeta), FS)
    x = np.ones(400)
    x[0] = 0.0  # at rest at 0, then a unit step from sample 1
    y = np.concatenate([tr.respond(x[:37]), tr.respond(x[37:])])  # state carried
    t = np.arange(399) / FS
    wn = 2 * np.pi * fn
    if zeta < 1:
        wd = wn * np.sqrt(1 - zeta**2)
        expected = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) +
                                                  zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))
    elif zeta == 1:
        expected = 1 - np.exp(-wn * t) * (1 + wn * t)
    else:
        s1, s2 = -wn * (zeta - np.sqrt(zeta**2 - 1)), -wn * (zeta + np.sqrt(zeta**2 - 1))
        expected = 1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2)
    assert np.max(np.abs(y[1:] - expected)) < 1e-12


def test_bandwidth_is_the_minus_3db_frequency_at_default_damping():
    fn = 200.0
    tr = Transducer(TransducerSettings(bandwidth=fn), FS)
    t = np.arange(40_000) / FS
    y = tr.respond(np.sin(2 * np.pi * fn * t))
    amplitude = np.max(np.abs(y[20_000:]))
    assert amplitude == pytest.approx(1 / math.sqrt(2), rel=3e-3)  # ZOH: exact for steps


def test_filter_restarts_at_rest_after_a_gap():
    tr = Transducer(TransducerSettings(bandwidth=200.0), FS)
    x = np.full(100, 5e6)
    x[40:60] = np.nan
    y = tr.respond(x)
    assert np.isnan(y[40:60]).all()
    assert np.allclose(y[:40], 5e6) and np.allclose(y[60:], 5e6)  # at rest at each run's start


def test_gain_offset_quantisation_and_saturation():
    settings = TransducerSettings(gain=1.01, offset=2e4, resolution=1e4, range_min=-1e5,
                                  range_max=4e5)
    instrument = Instrument(settings, FS)
    ideal = np.column_stack([np.linspace(-3e5, 6e5, 901), np.full(901, 123_456.0)])
    out = instrument.process(0, ideal)
    expected = np.clip(np.round((1.01 * ideal + 2e4) / 1e4) * 1e4, -1e5, 4e5)
    assert np.array_equal(out, expected)
    assert out[0, 0] == -1e5 and out[-1, 0] == 4e5
    assert out[0, 1] == 140_000.0  # 1.01 * 123456 + 2e4 = 144690.6 Pa = 14.47 counts -> 14
    assert len(np.unique(out[:, 0])) == 51  # -1e5 .. 4e5 in counts of 1e4


def test_range_must_be_ordered():
    with pytest.raises(ParameterError, match='sensor_range_min.*below the maximum'):
        TransducerSettings(range_min=1e6, range_max=0.0)
    with pytest.raises(ParameterError, match="'sensor_damping'"):
        TransducerSettings.from_parameters({'sensor_damping': 0.0})


def test_stuck_holds_the_reading_at_its_start_across_messages():
    faults = parse_faults('[{channel: p1, kind: stuck, start: 0.25, duration: 0.5}]')
    ideal = ramp(20_000)
    out = run(Instrument(TransducerSettings(), FS, faults), ideal, [200])
    t = np.arange(20_000) / FS
    on = (t >= 0.25) & (t < 0.75)
    assert on.sum() == 10_000
    assert np.all(out[on, 0] == ideal[np.argmax(on), 0])  # 2.5e5 Pa, held
    assert np.array_equal(out[~on, 0], ideal[~on, 0])
    assert np.array_equal(out[:, 1], ideal[:, 1])  # p2 untouched


def test_each_signal_fault_kind():
    n = 4000
    ideal = ramp(n)
    t = np.arange(n) / FS
    on = (t >= 0.05) & (t < 0.15)
    settings = TransducerSettings(range_min=-2e6, range_max=3e6, seed=1)

    def one(entry: str) -> np.ndarray:
        faults = parse_faults(f'[{{{entry}, start: 0.05, duration: 0.1}}]')
        out = run(Instrument(settings, FS, faults), ideal, [200])
        assert np.array_equal(out[~on], ideal[~on])
        return out[on]

    assert np.array_equal(one('channel: p2, kind: offset, value: 1e5'),
                          ideal[on] + [0.0, 1e5])
    assert np.array_equal(one('channel: both, kind: gain, value: 2.0'), 2 * ideal[on])
    drift = one('channel: p1, kind: drift, value: 1e6')
    assert np.allclose(drift[:, 0] - ideal[on, 0], 1e6 * (t[on] - 0.05), rtol=0, atol=1e-6)
    noisy = one('channel: p1, kind: noise, value: 5e4') - ideal[on]
    assert np.sqrt(np.mean(noisy[:, 0] ** 2)) == pytest.approx(5e4, rel=0.06)
    assert np.array_equal(noisy[:, 1], np.zeros(on.sum()))
    spikes = one('channel: p1, kind: spike, value: 1e6, rate: 200') - ideal[on]
    hits = np.flatnonzero(spikes[:, 0])
    assert 15 <= len(hits) <= 30  # 200/s over 0.1 s: 20 expected
    assert np.all(spikes[hits, 0] == pytest.approx(1e6))
    assert np.all(one('channel: p2, kind: saturate')[:, 1] == 3e6)
    assert np.all(one('channel: p2, kind: saturate, value: -1')[:, 1] == -2e6)
    assert np.isnan(one('channel: both, kind: nan')).all()


def test_message_faults_drop_and_delay_whole_messages():
    faults = parse_faults('[{kind: dropout, start: 1.0, duration: 1.0}, '
                          '{kind: delay, value: 0.25, start: 3.0, duration: 1.0}]')
    instrument = Instrument(TransducerSettings(), FS, faults)
    fates = [instrument.message_fate(k, 200) for k in range(0, 5 * 20_000, 200)]
    dropped = [i for i, (drop, _) in enumerate(fates) if drop]
    assert dropped == list(range(100, 200))  # the messages of t in [1, 2): 1 s of samples
    delayed = [i for i, (_, delay) in enumerate(fates) if delay]
    assert delayed == list(range(300, 400)) and fates[300][1] == 0.25
    assert instrument.active(1.5) == ['dropout'] and instrument.active(2.5) == []
    assert instrument.active(3.0) == ['delay']


def test_active_labels_and_omitted_start_is_now():
    faults = parse_faults('[{channel: p1, kind: stuck, duration: 1.0}, '
                          '{channel: both, kind: offset, value: 1.0}]', now=12.5)
    assert faults[0].start == 12.5 and faults[0].end == 13.5
    assert faults[1].end == math.inf
    instrument = Instrument(TransducerSettings(), FS, faults)
    assert instrument.active(12.0) == []
    assert instrument.active(13.0) == ['offset:both', 'stuck:p1']
    assert instrument.active(100.0) == ['offset:both']


@pytest.mark.parametrize('text, entry, field', [
    ('[{channel: p1, kind: stuk}]', 0, 'kind'),
    ('[{channel: p1, kind: stuck}, {channel: p3, kind: stuck}]', 1, 'channel'),
    ('[{channel: p1, kind: offset}]', 0, 'value'),
    ('[{channel: p1, kind: stuck, value: 3}]', 0, 'value'),
    ('[{channel: p1, kind: stuck, duration: -1}]', 0, 'duration'),
    ('[{channel: p1, kind: stuck, start: x}]', 0, 'start'),
    ('[{kind: dropout, channel: p1}]', 0, 'channel'),
    ('[{kind: delay, value: 100}]', 0, 'value'),
    ('[{channel: p1, kind: noise, value: -1}]', 0, 'value'),
    ('[{channel: p1, kind: offset, value: .nan}]', 0, 'value'),
    ('[{channel: p1, kind: offset, value: 1, rate: 2}]', 0, 'rate'),
    ('[{channel: p1, kind: stuck, colour: red}]', 0, 'colour'),
    ('[{channel: p1}]', 0, 'kind'),
])
def test_invalid_lists_are_refused_with_the_entry_and_field(text, entry, field):
    with pytest.raises(ParameterError) as info:
        parse_faults(text)
    assert f'entry {entry}' in str(info.value) and f"'{field}'" in str(info.value)


@pytest.mark.parametrize('text', ['[{a: 1', '5', 'kind: [stuck', '[1, 2]'])
def test_malformed_yaml_is_refused_with_a_reason(text):
    with pytest.raises(ParameterError, match='parameter faults'):
        parse_faults(text)


def test_empty_list_clears_and_yaml_reads_1e5():
    assert parse_faults('[]') == () and parse_faults('') == () and parse_faults('  ') == ()
    assert parse_faults('[{channel: p2, kind: drift, value: 1e5}]')[0].value == 1e5
    instrument = Instrument(TransducerSettings(), FS,
                            parse_faults('[{channel: p1, kind: nan}]'))
    instrument.faults = parse_faults('[]')
    assert instrument.ideal


def test_reset_restarts_the_filter_and_forgets_stuck_readings():
    faults = parse_faults('[{channel: p1, kind: stuck, start: 0.0}]')
    instrument = Instrument(TransducerSettings(bandwidth=100.0), FS, faults)
    first = instrument.process(0, np.column_stack([np.full(10, 1e6), np.full(10, 3e6)]))
    assert np.allclose(first[:, 0], 1e6, rtol=1e-12) and len(np.unique(first[:, 0])) == 1
    instrument.reset()
    again = instrument.process(0, np.full((10, 2), 2e6))  # at rest at 2 MPa again
    assert np.allclose(again, 2e6, rtol=1e-12) and len(np.unique(again[:, 0])) == 1


def test_a_scheduled_change_lands_on_its_exact_sample():
    from igp_sim.instrument.delay import DelayLine

    ideal = ramp(1000)
    instrument = Instrument(TransducerSettings(), FS)
    instrument.schedule(333, settings=TransducerSettings(offset=5.0),
                        faults=parse_faults('[{channel: p2, kind: nan}]', 333 / FS))
    out = run(instrument, ideal, [200])
    assert np.array_equal(out[:333], ideal[:333])
    assert np.array_equal(out[333:, 0], ideal[333:, 0] + 5.0) and np.isnan(out[333:, 1]).all()
    line = DelayLine()
    line.push(0.5, 'a')
    line.push(0.2, 'b')  # released after 'a': order is kept
    assert line.pop_due(0.3) == [] and line.pop_due(0.5) == ['a', 'b'] and len(line) == 0


def test_a_params_file_campaign_loads_and_validates():
    from pathlib import Path

    from igp_sim.parameters import load_yaml

    path = Path(__file__).resolve().parent.parent / 'config' / 'fault_campaign.yaml'
    values = load_yaml(path)
    faults = parse_faults(values['faults'])
    assert [f.kind for f in faults] == ['stuck', 'drift', 'dropout', 'spike', 'saturate']
    assert TransducerSettings.from_parameters(values).noise > 0


SENSE_SETTINGS = TransducerSettings(bandwidth=1500.0, damping=0.6, noise=2e4, seed=7,
                                    resolution=1e3, range_min=-1e5, range_max=4e7,
                                    offset=2e3, gain=1.01)


def scipy_chain(x: np.ndarray, first: int, s: TransducerSettings) -> np.ndarray:
    """The transducer written with scipy and numpy (lfilter per run of finite samples from
    rest, ndtri noise, np.round, np.clip): an independent statement of the chain."""
    from scipy.signal import lfilter, lfilter_zi

    from igp_sim.instrument.transducer import biquad
    b, a = biquad(s.bandwidth, s.damping, FS)
    out = x.copy()
    for c in range(out.shape[1]):
        ok = np.isfinite(out[:, c])
        edges = np.flatnonzero(np.diff(np.concatenate(([0], ok, [0]))))
        for begin, end in zip(edges[::2], edges[1::2], strict=True):
            out[begin:end, c], _ = lfilter(b, a, out[begin:end, c],
                                           zi=lfilter_zi(b, a) * out[begin, c])
    out = out * s.gain + s.offset
    out += s.noise * standard_normal(s.seed, 0, 2 * first, 2 * len(out)).reshape(-1, 2)
    return np.clip(np.round(out / s.resolution) * s.resolution, s.range_min, s.range_max)


def test_the_compiled_transducer_gives_the_bits_of_the_scipy_chain():
    """``sensor_kernel`` (which pump_node's compiled loop runs too) computes what lfilter,
    ndtri and numpy compute, to the bit, with a gap of missing cells in one channel."""
    x = np.random.default_rng(3).normal(1e7, 3e6, (3000, 2))
    x[100:130, 0] = np.nan
    x[-1, 1] = np.nan
    out = Instrument(SENSE_SETTINGS, FS).process(500, x)
    np.testing.assert_array_equal(out, scipy_chain(x, 500, SENSE_SETTINGS))


def test_the_numpy_twin_without_numba_gives_the_same_bits(pure_python):
    """IGP_SIM_NO_JIT=1 runs ``sensor_kernel``'s numpy twins: the same readings."""
    import twins

    compiled = Instrument(SENSE_SETTINGS, FS).process(0, twins.instrument_input())
    np.testing.assert_array_equal(pure_python['instrument_two_messages'], compiled)


def test_the_filter_rest_state_is_lfilter_zi_to_the_bit():
    """``transducer.steady_state`` solves lfilter_zi's system the same way: equal arrays for
    the biquads of many bandwidths, dampings and rates, and for a few other filters."""
    from scipy.signal import butter, lfilter_zi

    from igp_sim.instrument.transducer import biquad, steady_state
    for bandwidth in (10.0, 300.0, 1500.0, 7000.0):
        for damping in (0.2, 0.707, 1.0, 3.0):
            for fs in (2e4, 1e5):
                b, a = biquad(bandwidth, damping, fs)
                np.testing.assert_array_equal(steady_state(b, a), lfilter_zi(b, a))
    for order in (1, 3, 5):
        b, a = butter(order, 0.1)
        np.testing.assert_array_equal(steady_state(b, a), lfilter_zi(b, a))
    b, a = np.array([0.2, 0.3, 0.1]), np.array([2.0, -0.5, 0.25])  # a[0] != 1: normalised
    np.testing.assert_array_equal(steady_state(b, a), lfilter_zi(b, a))


def test_a_filtered_transducer_does_not_import_scipy_signal():
    """scipy.signal takes about 1 s to import: building the bench instrument (and so
    pump_node's start) must not need it."""
    import subprocess
    import sys
    code = ('import sys; from igp_sim.instrument import Instrument, TransducerSettings; '
            'from igp_sim.instrument.instrument import warm_up; warm_up(); '
            'Instrument(TransducerSettings(bandwidth=1500.0, noise=1e4), 2e4); '
            'print(sorted(m for m in sys.modules if m.startswith("scipy.signal")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    assert out.strip().splitlines()[-1] == '[]', out
