"""pump_node's bench instrument over real DDS on loopback with p1 and p2 as sensors of their
own and faults that start on a condition: each channel of ``pressure`` equals scipy's ZOH
second-order filter of its own applied to ``pressure_true``; a stuck triggered by p1 above
30 MPa starts on the first sample above it; an on/off offset follows its period and duty; a
channel row set to NaN at run time gives the shared setting back; bad channel rows are
refused with the row named. One node process serves the module."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import Listener
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from scipy.signal import cont2discrete, lfilter, lfilter_zi

ROS_DOMAIN_ID = 78
RATE = 20_000.0
#: When the faults begin, s of stream time: late enough for the listener to have joined
#: (discovery on a loaded machine takes a few seconds) and seen the sensors settle.
START = 3.0
OWN = {'p1': (3000.0, 0.7), 'p2': (800.0, 1.0)}  # bandwidth Hz, damping
FAULTS = ('[{name: high, channel: p1, kind: stuck, trigger: p1, above: 3.0e+7, start: 3.0, '
          'duration: 0.2}, {name: flaky, channel: p2, kind: offset, value: 1.0e+6, start: 3.0, '
          'duration: 0.5, period: 0.1, duty: 0.25}]')


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args',
                       '-p', 'publish_true_pressure:=true',
                       '-p', f'sensor_p1_bandwidth:={OWN["p1"][0]}',
                       '-p', f'sensor_p1_damping:={OWN["p1"][1]}',
                       '-p', f'sensor_p2_bandwidth:={OWN["p2"][0]}',
                       '-p', f'sensor_p2_damping:={OWN["p2"][1]}',
                       '-p', f"faults:='{FAULTS}'")


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'sensors_listener', topics=('pressure', 'pressure_true'),
                   diag_prefix='/pump_node')
    assert lis.spin_until(lambda: min(len(s) for s in lis.streams.values()) >= 3, 20), \
        node.output()
    yield lis
    lis.close()


def set_parameter(listener, name, value):
    if isinstance(value, str):
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    return listener.call(SetParameters, '/pump_node/set_parameters', req).results[0]


def both(listener, t_end):
    """Readings and ideal rows on common t, up to at least ``t_end`` (continuous t)."""
    assert listener.spin_until(
        lambda: min(s[-1][2][-1, 0] for s in listener.streams.values()) >= t_end, 30)
    read, ideal = listener.rows('pressure'), listener.rows('pressure_true')
    common, i, j = np.intersect1d(read[:, 0], ideal[:, 0], return_indices=True)
    k = np.rint(common * RATE).astype(int)
    assert np.all(np.diff(k) == 1)  # no sample lost between the first and the last
    return k, read[i], ideal[j]


def zoh(bandwidth, damping):
    wn = 2 * math.pi * bandwidth
    b, a, _ = cont2discrete(([wn * wn], [1.0, 2 * damping * wn, wn * wn]), 1 / RATE, 'zoh')
    return b.ravel(), a


def test_each_channel_is_a_second_order_filter_of_its_own_and_faults_trigger(listener):
    k, read, ideal = both(listener, 3.7)
    before = k < START * RATE  # no fault yet
    assert before.sum() > 0.1 * RATE, 'the listener joined after the faults began'
    for c, channel in ((2, 'p1'), (3, 'p2')):
        b, a = zoh(*OWN[channel])
        x = ideal[before, c]
        y, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])  # from rest at the first received
        settled = k[before] >= k[0] + 0.02 * RATE  # (the filter state before it unknown)
        np.testing.assert_allclose(read[before, c][settled], y[settled], rtol=1e-9, atol=1e-3)
    # the stuck: from the first sample at or after t = START whose true p1 is above 30 MPa
    armed = k >= START * RATE
    first = k[armed][np.argmax(ideal[armed, 2] > 3e7)]
    on = (k >= first) & (k < first + 0.2 * RATE)
    assert np.all(read[on, 2] == read[k == first, 2]) and on.sum() == 4000
    assert read[k == first - 1, 2] != read[k == first, 2]
    # the on/off offset: +1 MPa on p2 for 25 ms of each 100 ms from t = START for 0.5 s
    b, a = zoh(*OWN['p2'])
    x = ideal[:, 3]
    filtered, _ = lfilter(b, a, x, zi=lfilter_zi(b, a) * x[0])
    window = (k >= START * RATE) & (k < (START + 0.5) * RATE) & (k >= k[0] + 0.02 * RATE)
    expected = 1e6 * ((k - START * RATE) % 2000 < 500)
    np.testing.assert_allclose(read[window, 3] - filtered[window], expected[window], atol=1e-3)


def test_a_channel_row_set_to_nan_gives_the_shared_setting_back(listener):
    assert set_parameter(listener, 'sensor_p2_bandwidth', math.nan).successful
    t_set = listener.streams['pressure'][-1][2][-1, 0]
    k, read, ideal = both(listener, t_set + 0.5)
    late = k >= (t_set + 0.2) * RATE  # (the change lands within a message period or two)
    assert np.array_equal(read[late, 3], ideal[late, 3])  # shared: ideal, no filter
    assert not np.array_equal(read[late, 2], ideal[late, 2])  # p1 keeps its own


@pytest.mark.parametrize('name, value, words', [
    ('sensor_p2_range_min', 2e12, "'sensor_p2_range_min'"),
    ('sensor_p1_noise', -5.0, "'sensor_p1_noise'"),
    ('sensor_p1_damping', 0.0, "'sensor_p1_damping'"),
])
def test_bad_channel_rows_are_refused_with_the_row_named(listener, name, value, words):
    result = set_parameter(listener, name, value)
    assert not result.successful and words in result.reason, result.reason
