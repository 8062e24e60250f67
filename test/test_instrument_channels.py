"""p1 and p2 as two transducers of their own (``sensor_p1_*``, ``sensor_p2_*`` over the shared
``sensor_*``), without ROS: each channel equals scipy's ZOH second-order filter and the numpy
chain of its own settings, in Python, in the compiled kernel the publishing loop runs, and in
its numpy twin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete, lfilter, lfilter_zi

from igp_sim.instrument import Instrument, TransducerSettings, sensor_kernel
from igp_sim.instrument.noise import standard_normal
from igp_sim.instrument.transducer import Transducer, ndtri_address
from igp_sim.parameters import ParameterError, spec, validate_value

FS = 20_000.0
#: shared settings with p1 and p2 each given some of their own
VALUES = {'sensor_bandwidth': 800.0, 'sensor_noise': 1e4, 'sensor_seed': 3,
          'sensor_resolution': 1e3, 'sensor_range_max': 5e7,
          'sensor_p1_bandwidth': 1500.0, 'sensor_p1_damping': 0.6, 'sensor_p1_gain': 1.02,
          'sensor_p2_bandwidth': 300.0, 'sensor_p2_damping': 1.0, 'sensor_p2_noise': 3e4,
          'sensor_p2_offset': -2e4, 'sensor_p2_resolution': 5e3, 'sensor_p2_range_min': -1e5}
#: each channel's settings as plain numbers (what VALUES means)
OWN = ({'bandwidth': 1500.0, 'damping': 0.6, 'gain': 1.02, 'offset': 0.0, 'noise': 1e4,
        'resolution': 1e3, 'range_min': -1e12, 'range_max': 5e7},
       {'bandwidth': 300.0, 'damping': 1.0, 'gain': 1.0, 'offset': -2e4, 'noise': 3e4,
        'resolution': 5e3, 'range_min': -1e5, 'range_max': 5e7})


def zoh(bandwidth: float, damping: float) -> tuple[np.ndarray, np.ndarray]:
    """scipy's zero-order-hold discretisation of wn^2 / (s^2 + 2 zeta wn s + wn^2)."""
    wn = 2 * math.pi * bandwidth
    b, a, _ = cont2discrete(([wn * wn], [1.0, 2 * damping * wn, wn * wn]), 1 / FS, 'zoh')
    return b.ravel(), a


def chain(x: np.ndarray, c: int, first: int = 0) -> np.ndarray:
    """Channel c through lfilter (from rest), gain, offset, ndtri noise, round and clip."""
    s = OWN[c]
    b, a = zoh(s['bandwidth'], s['damping'])
    y, _ = lfilter(b, a, x[:, c], zi=lfilter_zi(b, a) * x[0, c])
    y = y * s['gain'] + s['offset']
    y += s['noise'] * standard_normal(3, 0, 2 * first, 2 * len(x)).reshape(-1, 2)[:, c]
    return np.clip(np.round(y / s['resolution']) * s['resolution'], s['range_min'],
                   s['range_max'])


def signal(n: int = 4000) -> np.ndarray:
    t = np.arange(n) / FS
    return np.column_stack([1e7 + 5e6 * np.sign(np.sin(2 * np.pi * 40 * t)),
                            2e7 + 3e6 * np.sin(2 * np.pi * 150 * t)])


def test_two_bandwidths_each_equal_a_second_order_filter_of_their_own():
    settings = TransducerSettings.from_parameters(
        {'sensor_bandwidth': 800.0, 'sensor_p1_bandwidth': 1500.0, 'sensor_p1_damping': 0.6,
         'sensor_p2_bandwidth': 300.0, 'sensor_p2_damping': 1.0})
    x = signal()
    tr = Transducer(settings, FS)
    y = np.concatenate([tr.respond(x[:1234]), tr.respond(x[1234:])])  # state carried
    for c in (0, 1):
        b, a = zoh(OWN[c]['bandwidth'], OWN[c]['damping'])
        expected, _ = lfilter(b, a, x[:, c], zi=lfilter_zi(b, a) * x[0, c])
        np.testing.assert_allclose(y[:, c], expected, rtol=1e-12, atol=1e-6)
    assert np.max(np.abs(y[:, 0] - y[:, 1] - (x[:, 0] - x[:, 1]))) > 1e6  # not the same


def test_each_channel_equals_the_numpy_chain_of_its_own_settings():
    settings = TransducerSettings.from_parameters(VALUES)
    assert settings.channel(1) == TransducerSettings(**OWN[1], seed=3)
    x = signal()
    instrument = Instrument(settings, FS)
    out = np.concatenate([instrument.process(0, x[:999]), instrument.process(999, x[999:])])
    for c in (0, 1):
        np.testing.assert_allclose(out[:, c], chain(x, c), rtol=0, atol=1e-6)
        assert np.all(np.diff(np.unique(out[:, c])) % OWN[c]['resolution'] < 1e-6)


def test_the_compiled_loop_kernel_runs_the_channels_own_settings():
    """``sensor_kernel.sense`` on the coefficients ``loop_sensor`` hands the publishing loop:
    what ``process`` gives, to the bit."""
    settings = TransducerSettings.from_parameters(VALUES)
    x = signal(2000)
    coefficients, state, key = Instrument(settings, FS).loop_sensor(0, 2000)
    assert len(coefficients) == 2 * sensor_kernel.SIZE
    looped = x.copy()
    sensor_kernel.sense(looped, 0, coefficients, state.copy(), key, ndtri_address())
    np.testing.assert_array_equal(looped, Instrument(settings, FS).process(0, x))
    shared = Instrument(TransducerSettings(bandwidth=800.0), FS).loop_sensor(0, 10)[0]
    assert len(shared) == sensor_kernel.SIZE  # one block when the channels share


def test_the_numpy_twin_without_numba_gives_the_same_bits(pure_python):
    import twins

    settings = TransducerSettings.from_parameters(VALUES)
    x = twins.instrument_input()
    compiled = Instrument(settings, FS).process(0, x)
    np.testing.assert_array_equal(pure_python['instrument_per_channel'], compiled)


def test_one_channels_new_dynamics_restart_only_its_filter():
    settings = TransducerSettings(bandwidth=500.0)
    instrument = Instrument(settings, FS)
    x = np.full((200, 2), 1e6)
    instrument.process(0, x)
    step = np.full((200, 2), 2e6)
    before = instrument.process(200, step)  # both mid-response
    instrument.schedule(400, settings=TransducerSettings.from_parameters(
        {'sensor_p2_bandwidth': 100.0}, settings))
    reference = Instrument(settings, FS)
    reference.process(0, x)
    reference.process(200, step)
    after = instrument.process(400, step)
    np.testing.assert_array_equal(after[:, 0], reference.process(400, step)[:, 0])
    assert np.all(after[:, 1] == pytest.approx(2e6, rel=1e-12))  # at rest at its input
    assert before[-1, 1] != 2e6


def test_the_channel_rows_are_nan_until_set_and_nan_gives_the_shared_back():
    row = spec('sensor_p1_bandwidth')
    assert math.isnan(row.default) and row.inherits == 'sensor_bandwidth'
    assert 'or nan (as sensor_bandwidth)' in row.range_text
    assert math.isnan(validate_value('sensor_p2_gain', math.nan))
    with pytest.raises(ParameterError, match="'sensor_p2_noise'"):
        validate_value('sensor_p2_noise', -1.0)
    assert 'sensor_p1_seed' not in {r for r in ('sensor_p1_seed',) if _known(r)}
    own = TransducerSettings.from_parameters({'sensor_p1_noise': 5.0})
    assert own.channel(0).noise == 5.0 and own.channel(1).noise == 0.0
    back = TransducerSettings.from_parameters({'sensor_p1_noise': math.nan}, own)
    assert back == TransducerSettings() and back.shared
    shared_moved = TransducerSettings.from_parameters({'sensor_noise': 7.0}, own)
    assert (shared_moved.channel(0).noise, shared_moved.channel(1).noise) == (5.0, 7.0)
    with pytest.raises(ParameterError, match='sensor_p2_range_min=2e\\+06 Pa and '
                                             'sensor_range_max=1e\\+06 Pa'):
        TransducerSettings.from_parameters({'sensor_range_max': 1e6,
                                            'sensor_p2_range_min': 2e6})


def _known(name: str) -> bool:
    try:
        spec(name)
    except ParameterError:
        return False
    return True
