"""pump_node as a bench instrument over real DDS on loopback: the
default stays above vacuum, transducer noise against pressure_true, faults set at run time
(stuck, dropout, invalid, cleared) named in /diagnostics, and ~/reset. One node process at the
default 20 kHz serves the module; each check runs a second or two of stream."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import Listener
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from std_srvs.srv import Trigger

ROS_DOMAIN_ID = 68
RATE = 20_000.0
NOISE = 1e5


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args',
                       '-p', 'publish_true_pressure:=true', '-p', f'sensor_noise:={NOISE}',
                       '-p', 'sensor_seed:=7')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'bench_listener',
                   topics=('pressure', 'pressure_true', 'volume'), diag_prefix='/pump_node')
    assert lis.spin_until(lambda: min(len(s) for s in lis.streams.values()) >= 3, 20), \
        node.output()
    yield lis
    lis.close()


def call(listener, srv_type, name, request, timeout=10.0):
    return listener.call(srv_type, f'/pump_node/{name}', request, timeout)


def set_faults(listener, text):
    pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)
    req = SetParameters.Request(parameters=[Parameter(name='faults', value=pv)])
    return call(listener, SetParameters, 'set_parameters', req).results[0]


def get_faults(listener):
    res = call(listener, GetParameters, 'get_parameters', GetParameters.Request(names=['faults']))
    return res.values[0].string_value


def messages_from(listener, topic, count):
    """The messages on ``topic`` after the first ``count``, as (receive time, rows)."""
    return [(r, rows) for r, _, rows in listener.streams[topic][count:]]


def newest_t(listener, topic='pressure'):
    return listener.streams[topic][-1][2][-1, 0]


def wait_t(listener, t, topic='pressure', timeout=20.0):
    assert listener.spin_until(lambda: newest_t(listener, topic) >= t, timeout)


def test_default_stream_stays_above_vacuum_and_noise_has_the_set_rms(listener):
    t0 = newest_t(listener, 'pressure_true')
    wait_t(listener, t0 + 1.0, 'pressure_true')
    wait_t(listener, t0 + 1.0)
    ideal = listener.rows('pressure_true')
    assert np.nanmin(ideal[:, 2:]) > -101_325.0  # the free-air default cavitates, not below
    assert np.nanmax(ideal[:, 2:]) > 5e7  # and the trapped-oil peaks are still there
    read = listener.rows('pressure')
    common, i, j = np.intersect1d(read[:, 0], ideal[:, 0], return_indices=True)
    assert len(common) >= 20_000
    for c in (2, 3):
        d = read[i, c] - ideal[j, c]
        d = d[np.isfinite(d)]
        assert np.sqrt(np.mean(d**2)) == pytest.approx(NOISE, rel=0.15)
        assert abs(np.mean(d)) < 5 * NOISE / math.sqrt(len(d))
    assert np.array_equal(read[i, :2], ideal[j, :2])  # same grid, same layout


def test_stuck_fault_set_at_run_time_holds_p1_while_p2_moves(listener):
    count = len(listener.streams['pressure'])
    diag_count = len(listener.diagnostics)
    result = set_faults(listener, '[{channel: p1, kind: stuck, duration: 1.0}]')
    assert result.successful, result.reason
    t_set = newest_t(listener)
    wait_t(listener, t_set + 1.6)
    rows = np.concatenate([r for _, r in messages_from(listener, 'pressure', count)])
    p1 = rows[:, 2]
    same = np.concatenate(([False], p1[1:] == p1[:-1]))
    # the longest run of identical p1 samples
    edges = np.flatnonzero(np.diff(np.concatenate(([0], same.astype(int), [0]))))
    longest = max(b - a for a, b in zip(edges[::2], edges[1::2], strict=True)) + 1
    assert longest == pytest.approx(20_000, abs=2)
    start = edges[::2][np.argmax(edges[1::2] - edges[::2])] - 1
    stuck = slice(start, start + longest)
    assert np.std(rows[stuck, 3]) > 1e5  # p2 moves meanwhile
    statuses = [s for s in listener.diagnostics[diag_count:]]
    named = [s for s in statuses if any(kv.key == 'active_faults' and kv.value == 'stuck:p1'
                                        for kv in s.values)]
    assert named, [s.message for s in statuses]
    assert all(int.from_bytes(s.level, 'little') == 1 for s in named)  # WARN
    assert 'faults active: stuck:p1' in named[0].message


def test_dropout_leaves_a_gap_between_messages(listener):
    # from the last message before the fault is set: the fault starts at the node's "now",
    # which may come before the listener receives any further message
    count = len(listener.streams['pressure']) - 1
    result = set_faults(listener, '[{kind: dropout, duration: 1.0}]')
    assert result.successful, result.reason
    t_set = newest_t(listener)
    wait_t(listener, t_set + 1.5)
    msgs = messages_from(listener, 'pressure', count)
    received = np.array([r for r, _ in msgs])
    first_t = np.array([rows[0, 0] for _, rows in msgs])
    last_t = np.array([rows[-1, 0] for _, rows in msgs])
    assert np.max(np.diff(received)) >= 0.8
    gap = np.max(first_t[1:] - last_t[:-1])
    assert gap == pytest.approx(1.0, abs=0.02)  # those samples are lost, t continues
    # volume drops out alike; pressure_true carries on (the bench's ground truth)
    true_t = listener.rows('pressure_true')[:, 0]
    assert np.max(np.diff(true_t[true_t > t_set])) < 1e-4 + 1e-9


def test_delay_holds_messages_back_in_order_and_loses_none(listener):
    count = len(listener.streams['pressure']) - 1  # as for the dropout: the message before
    result = set_faults(listener, '[{kind: delay, value: 0.3, duration: 0.5}]')
    assert result.successful, result.reason
    t_set = newest_t(listener)
    wait_t(listener, t_set + 1.2)
    msgs = messages_from(listener, 'pressure', count)
    received = np.array([r for r, _ in msgs])
    rows = np.concatenate([r for _, r in msgs])
    np.testing.assert_allclose(np.diff(rows[:, 0]), 1.0 / RATE, rtol=0, atol=1e-9)  # none lost
    assert np.max(np.diff(received)) >= 0.25  # the stream paused while the delay set in
    diag_count = len(listener.diagnostics)
    assert listener.spin_until(lambda: len(listener.diagnostics) > diag_count, 5)
    assert int(listener.last_diagnostic()['messages_delayed']) >= 40


def test_invalid_list_is_refused_whole_with_a_reason_and_empty_clears(listener):
    assert set_faults(listener, '[{channel: p2, kind: offset, value: 1e6}]').successful
    bad = set_faults(listener, '[{channel: p1, kind: stuck}, {channel: p4, kind: drift}]')
    assert not bad.successful
    assert 'entry 1' in bad.reason and "'channel'" in bad.reason and 'p1, p2, both' in bad.reason
    assert get_faults(listener) == '[{channel: p2, kind: offset, value: 1e6}]'  # unchanged
    assert set_faults(listener, '[]').successful
    t_set = newest_t(listener)
    wait_t(listener, t_set + 0.3, 'pressure_true')
    wait_t(listener, t_set + 0.3)
    read, ideal = listener.rows('pressure'), listener.rows('pressure_true')
    common, i, j = np.intersect1d(read[:, 0], ideal[:, 0], return_indices=True)
    late = common > t_set + 0.1
    d = read[i, 3][late] - ideal[j, 3][late]
    assert abs(np.mean(d)) < 5 * NOISE / math.sqrt(late.sum())  # the offset is gone
    diag_count = len(listener.diagnostics)
    assert listener.spin_until(lambda: len(listener.diagnostics) > diag_count + 1, 5)
    assert listener.last_diagnostic()['active_faults'] == 'none'


def test_reset_restarts_the_stream_at_t_0(listener, node):
    wait_t(listener, 1.0)  # well past t = 0
    count = len(listener.streams['pressure'])
    response = call(listener, Trigger, 'reset', Trigger.Request())
    assert response.success and 't = 0' in response.message

    def firsts():
        return [rows[0, 0] for _, rows in messages_from(listener, 'pressure', count)]

    # t near 0 again (after any backlog the node was still publishing)
    assert listener.spin_until(lambda: sum(t < 0.05 for t in firsts()) >= 1 and
                               len(listener.streams['pressure']) > count + 5, 10)
    first = firsts()
    restart = next(k for k, t in enumerate(first) if t < 0.05)
    assert first[restart] == 0.0  # the stream restarted at t = 0 exactly
    assert np.all(np.diff(first[restart:]) > 0)
    assert '~/reset: restarting the stream at t = 0' in node.output()
    deadline = time.monotonic() + 5
    while listener.last_diagnostic()['resets'] != '1' and time.monotonic() < deadline:
        listener.spin_for(0.2)
    assert listener.last_diagnostic()['resets'] == '1'
