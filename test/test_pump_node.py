"""pump_node on the wall clock, over real DDS on loopback: layout, continuity, speed step, bad
input, parameters, diagnostics. One node process serves the whole module."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest
from conftest import Listener
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
from std_msgs.msg import Float64

from igp_sim.parameters import spec

ROS_DOMAIN_ID = 61
# A quarter of the default sample rate keeps the node in real time on a loaded test machine;
# the lockstep tests run the defaults.
RATE = 5000.0
N = 100  # samples per message at 50 messages/s


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', f'sample_rate:={RATE}',
                       '-p', f'publish_rate:={RATE / N}')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    """The test's node; ``listener.stream_start`` is the clock time (s) of the stream's first
    sample from /diagnostics (``stream_start_s``): sample t lies at clock stream_start + t."""
    lis = Listener(rclpy_context, 'test_listener', topics=('pressure', 'volume'),
                   diag_prefix='/pump_node')
    assert lis.spin_until(lambda: min(len(s) for s in lis.streams.values()) >= 3, 20), \
        node.output()
    assert lis.spin_until(lambda: lis.diagnostics and math.isfinite(
        float(lis.last_diagnostic()['stream_start_s'])), 5), node.output()
    lis.stream_start = float(lis.last_diagnostic()['stream_start_s'])
    yield lis
    lis.close()


@pytest.fixture(scope='module')
def inputs(listener):
    pubs = {name: listener.node.create_publisher(Float64, name, 10)
            for name in ('speed', 'inlet_pressure', 'outlet_pressure')}
    assert listener.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()))
    return pubs


def call(listener, srv_type, name, request, timeout=10.0):
    return listener.call(srv_type, f'/pump_node/{name}', request, timeout)


def set_param(listener, name, value):
    """Set one parameter through the service; the SetParametersResult."""
    kind = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
            float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}[type(value)]
    field = {bool: 'bool_value', int: 'integer_value', float: 'double_value',
             str: 'string_value'}[type(value)]
    pv = ParameterValue(type=kind, **{field: value})
    req = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
    return call(listener, SetParameters, 'set_parameters', req).results[0]


def speeds(rows):
    """Speed (rad/s) between consecutive samples from the unwrapped angle."""
    return np.diff(np.unwrap(rows[:, 1])) * RATE


def fresh(listener, seconds, topic='pressure', skip=0.0):
    """The samples from ``skip`` to ``seconds`` s of node (wall) clock time from now.

    Waits for them by sample time, so a node lagging behind the clock is not a failure."""
    t0 = time.time() - listener.stream_start + skip  # as t: s since the stream start
    t1 = t0 + seconds - skip
    stream = listener.streams[topic]
    assert listener.spin_until(lambda: stream and stream[-1][2][-1, 0] >= t1, 15)
    rows = np.concatenate([r for _, _, r in stream if r[-1, 0] >= t0 and r[0, 0] < t1])
    return rows[(rows[:, 0] >= t0) & (rows[:, 0] < t1)]


def diagnostic_after(listener, t):
    """The first diagnostics status received after monotonic time ``t``."""
    count = len(listener.diagnostics)
    assert listener.spin_until(lambda: len(listener.diagnostics) > count, 5)
    if time.monotonic() - t < 0.05:  # it may have been sent just before t
        count = len(listener.diagnostics)
        assert listener.spin_until(lambda: len(listener.diagnostics) > count, 5)
    return listener.last_diagnostic()


def test_layout_labels(listener):
    for topic, channels in (('pressure', 't,angle,p1,p2'), ('volume', 't,angle,V1,V2,V')):
        msg = listener.msgs[topic][0]
        k = len(channels.split(','))
        dims = msg.layout.dim
        assert [(d.label, d.size, d.stride) for d in dims] == [('sample', N, N * k),
                                                                 (channels, k, k)]
        assert msg.layout.data_offset == 0
        assert len(msg.data) == N * k


def test_stream_is_continuous_across_many_messages(listener):
    listener.spin_for(1.2)
    p = listener.rows('pressure')
    v = listener.rows('volume')
    assert len(p) >= 50 * N
    t = p[:, 0]
    index = np.round((t - t[0]) * RATE)
    np.testing.assert_array_equal(index, np.arange(len(t)))  # none lost, duplicated or shifted
    first = round(t[0] * RATE)  # t is sample k's k / RATE, exactly
    np.testing.assert_array_equal(t, (first + np.arange(len(t))) / RATE)
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=0, atol=1e-12)
    n = min(len(p), len(v))
    np.testing.assert_array_equal(p[:n, :2], v[:n, :2])  # same t and angle on both topics
    for cell in (0, 1):  # no non-finite pressure for an existing cell
        exists = np.isfinite(v[:n, 2 + cell])
        assert np.isfinite(p[:n, 2 + cell][exists]).all()
    # t counts from the stream start, which is on the node's (wall) clock
    assert abs(listener.stream_start + t[-1] - time.time()) < 1.0


def test_speed_step_takes_effect_within_a_publish_period(listener, inputs):
    inputs['speed'].publish(Float64(data=100.0))
    fresh(listener, 0.2)
    sent = time.time()
    inputs['speed'].publish(Float64(data=400.0))
    rows = fresh(listener, 0.4)
    w = speeds(rows)
    changed = np.flatnonzero(np.abs(w - 400.0) < 1e-6)
    assert len(changed), 'the step never showed'
    first = changed[0]
    assert np.all(np.abs(w[:first] - 100.0) < 1e-6)
    assert np.all(np.abs(w[first:] - 400.0) < 1e-6)
    t_change = listener.stream_start + rows[first, 0]  # on the clock
    assert t_change - sent < 0.05, 'the step applied later than the sample after its arrival'
    assert t_change - sent > -0.01


def test_bad_input_is_rejected_and_counted(listener, inputs, node):
    inputs['speed'].publish(Float64(data=200.0))
    inputs['outlet_pressure'].publish(Float64(data=5e6))
    fresh(listener, 0.2)
    before = diagnostic_after(listener, time.monotonic())
    bad = [('speed', math.nan), ('speed', math.inf), ('speed', -math.inf), ('speed', 5000.0),
           ('speed', -10.0), ('inlet_pressure', math.nan), ('inlet_pressure', 1e9),
           ('outlet_pressure', math.inf), ('outlet_pressure', -1e6)]
    sent = time.monotonic()
    for name, value in bad:
        inputs[name].publish(Float64(data=value))
    rows = fresh(listener, 0.3, skip=-0.1)
    after = diagnostic_after(listener, sent)
    for name in ('speed', 'inlet_pressure', 'outlet_pressure'):
        expected = sum(1 for n, _ in bad if n == name)
        assert int(after[f'rejected_{name}']) - int(before[f'rejected_{name}']) == expected
    assert int(after['inputs_rejected']) - int(before['inputs_rejected']) == len(bad)
    assert after['level'] == 1 and 'inputs rejected' in after['message']  # WARN
    assert float(after['speed_rad_s']) == 200.0  # the last good values stay in force
    assert float(after['outlet_pressure_pa']) == 5e6
    assert np.all(np.abs(speeds(rows) - 200.0) < 1e-6)
    assert np.isfinite(rows[:, :2]).all()
    out = node.output()
    # one warning per topic and second (throttled), naming the value and the valid range
    assert "speed: rejected nan: parameter 'speed': invalid value nan (not finite)" in out
    # the range that applies without allow_reverse, not the table's [-1100, 1100]
    assert '[0, 1100]' in out and '[-1100, 1100]' not in out and 'keeping 200 rad/s' in out
    assert out.count('/speed: rejected') == 1
    assert node.proc.poll() is None


def test_parameter_rejection_names_value_and_range(listener):
    r = set_param(listener, 'speed', 5000.0)
    assert not r.successful and '5000' in r.reason and '1100' in r.reason
    r = set_param(listener, 'speed', 5000)  # an integer for a double: converted, then checked
    assert not r.successful and '5000' in r.reason and '1100' in r.reason
    r = set_param(listener, 'speed', -5.0)
    assert not r.successful and 'allow_reverse' in r.reason
    r = set_param(listener, 'discharge_coeff', 0.0)  # open bound (0, 1]
    assert not r.successful and '(0, 1]' in r.reason
    for name, value in (('sample_rate', 10_000.0), ('teeth_pinion', 12)):
        r = set_param(listener, name, value)
        assert not r.successful and 'read-only' in r.reason


def test_parameter_changes_apply(listener):
    assert set_param(listener, 'bulk_modulus', 1.2e9).successful
    req = GetParameters.Request(names=['bulk_modulus'])
    assert call(listener, GetParameters, 'get_parameters', req).values[0].double_value == 1.2e9
    assert set_param(listener, 'speed', 250.0).successful  # the speed parameter is an input too
    rows = fresh(listener, 0.3, skip=0.1)
    assert np.all(np.abs(speeds(rows) - 250.0) < 1e-6)
    assert set_param(listener, 'allow_reverse', True).successful
    assert set_param(listener, 'speed', -100.0).successful
    assert not set_param(listener, 'allow_reverse', False).successful  # speed < 0 in force
    rows = fresh(listener, 0.2, skip=0.05)
    assert np.all(np.abs(speeds(rows) + 100.0) < 1e-6)
    assert set_param(listener, 'speed', 0.0).successful  # a stopped pump
    rows = fresh(listener, 0.2, skip=0.05)
    assert np.all(speeds(rows) == 0.0)
    assert set_param(listener, 'allow_reverse', False).successful


def test_descriptors_come_from_the_table(listener):
    req = DescribeParameters.Request(names=['speed', 'sample_rate', 'teeth_pinion',
                                            'tip_convention'])
    d = {x.name: x for x in call(listener, DescribeParameters, 'describe_parameters',
                                  req).descriptors}
    row = spec('speed')
    assert row.description in d['speed'].description and 'rad/s' in d['speed'].description
    fr = d['speed'].floating_point_range[0]
    assert (fr.from_value, fr.to_value) == (row.low, row.high)
    assert not d['speed'].read_only and d['sample_rate'].read_only
    ir = d['teeth_pinion'].integer_range[0]
    assert (ir.from_value, ir.to_value) == (spec('teeth_pinion').low, spec('teeth_pinion').high)
    assert "'paper'" in d['tip_convention'].additional_constraints


def test_diagnostics(listener, node):
    diag = diagnostic_after(listener, time.monotonic())
    for key in ('real_time_factor', 'lag_s', 'samples_produced', 'inputs_rejected',
                'solver_status', 'cpu_percent', 'solver_speed_x_realtime'):
        assert key in diag
    assert diag['level'] == 0, diag
    assert abs(float(diag['real_time_factor']) - 1.0) < 0.2
    assert float(diag['lag_s']) < 0.05
    assert int(diag['samples_produced']) > 0
    # the stream start's clock time: logged at start, exact to the ns in diagnostics
    logged = re.findall(r'stream started at clock t=(\d+\.\d{9}) s', node.output())
    assert logged == [diag['stream_start_s']]
    assert abs(float(diag['sim_time_s']) - time.time()) < 1.0
    assert 0 < float(diag['sim_time_s']) - float(diag['stream_start_s']) < 3600


def test_writes_through_the_compiled_loop_with_the_writer_profile(listener, node):
    diag = diagnostic_after(listener, time.monotonic())
    # after its first message the node publishes from the compiled loop (inputs changed by
    # the tests above go through Python for a message or so)
    assert int(diag['messages_from_compiled_loop']) > 0.5 * int(diag['messages_published'])
    output = node.output()
    assert 'Fast DDS writer profile' in output and 'NACK suppression 5 ms' in output
    assert 'XMLPARSER' not in output and 'Error' not in output, output


def test_a_load_area_has_no_effect_in_the_fixed_circuit_and_says_so(listener, node):
    pub = listener.node.create_publisher(Float64, 'load_area', 10)
    try:
        assert listener.spin_until(lambda: pub.get_subscription_count() > 0)
        pub.publish(Float64(data=2e-6))
        assert listener.spin_until(lambda: '/load_area: 2e-06 has no effect with circuit: '
                                   'fixed' in node.output(), 5), node.output()
        pub.publish(Float64(data=-1.0))  # and a bad one is refused with the table's range
        assert listener.spin_until(lambda: "/load_area: rejected -1.0: parameter 'load_area': "
                                   'invalid value -1.0; valid range [0, 0.01] m^2'
                                   in node.output(), 5), node.output()
    finally:
        listener.node.destroy_publisher(pub)
