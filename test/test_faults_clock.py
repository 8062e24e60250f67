"""Fault injection on pump_node's clock, with a real /clock publisher and parameter calls:
a forward leap beyond the backlog skips ahead on the same grid (counted, logged, no flood), a
small one is caught up sample by sample, and use_sim_time toggled at run time keeps the node
near real time at a bounded message rate."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from conftest import Listener, hold_clock, tick
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

ROS_DOMAIN_ID = 71
RATE = 5000.0
N = 100  # samples per message at 50 messages/s
ARGS = ('-p', f'sample_rate:={RATE}', '-p', f'publish_rate:={RATE / N}')
T0_NS = 100 * 10**9
TICK_NS = 20 * 10**6  # one message period


def t_of(stream):
    return np.concatenate([rows[:, 0] for _, _, rows in stream])


def status(lis):
    """Key/values of a status surely sent after now."""
    for _ in range(2):
        count = len(lis.diagnostics)
        assert lis.spin_until(lambda count=count: len(lis.diagnostics) > count, 5)
    return lis.last_diagnostic()


@pytest.fixture
def sim_pump(launch_node, rclpy_context):
    node = launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', 'use_sim_time:=true',
                       *ARGS)
    lis = Listener(rclpy_context, 'clock_driver', topics=('pressure',), diag_prefix='/pump_node')
    clock = lis.node.create_publisher(
        Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    assert lis.spin_until(lambda: clock.get_subscription_count() and all(
        s.get_publisher_count() for s in lis.subs), 20)
    hold_clock(lis, clock, node, T0_NS)
    yield node, lis, clock
    lis.close()
    assert node.stop() == 0


def test_a_leap_of_an_hour_skips_ahead_without_flooding(sim_pump):
    node, lis, clock = sim_pump
    stream = lis.streams['pressure']
    for i in (1, 2):
        tick(clock, T0_NS + i * TICK_NS)
        assert lis.spin_until(lambda i=i: len(stream) == i, 10), node.output()
    leap = T0_NS + 3600 * 10**9
    for i in range(4):  # the leap, then three message periods on from there
        tick(clock, leap + i * TICK_NS)
        lis.spin_for(0.15)
    lis.spin_for(0.3)
    # 2 messages before, 3 after: not the 180 000 of the hour in between
    assert len(stream) == 5, (len(stream), node.output())
    t = t_of(stream)
    skip_to = 3600 * round(RATE)  # the message holding the new time starts at sample 18e6
    expected = np.concatenate([np.arange(2 * N), skip_to + np.arange(3 * N)]) / RATE
    np.testing.assert_array_equal(t, expected)  # the same exact grid, with a gap
    out = node.output()
    skipped = skip_to - 2 * N
    assert f'the clock leapt ahead by {skipped / RATE:.6f} s: skipping {skipped} samples' in out
    diag = status(lis)
    assert diag['samples_skipped'] == str(skipped) and diag['clock_skips'] == '1'
    assert diag['stream_start_s'] == '100.000000000'  # not restarted
    assert float(diag['lag_s']) < 0.05


def test_a_small_leap_is_caught_up_sample_by_sample(sim_pump):
    node, lis, clock = sim_pump
    stream = lis.streams['pressure']
    tick(clock, T0_NS + TICK_NS)
    assert lis.spin_until(lambda: len(stream) == 1, 10), node.output()
    tick(clock, T0_NS + 26 * TICK_NS)  # 0.5 s ahead: within the backlog
    assert lis.spin_until(lambda: len(stream) == 26, 10), node.output()
    lis.spin_for(0.2)
    assert len(stream) == 26
    np.testing.assert_array_equal(t_of(stream), np.arange(26 * N) / RATE)
    assert status(lis)['samples_skipped'] == '0'


def set_use_sim_time(lis, value):
    pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    client = lis.node.create_client(SetParameters, '/pump_node/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name='use_sim_time', value=pv)]))
        assert lis.spin_until(future.done, 10)
        assert future.result().results[0].successful
    finally:
        lis.node.destroy_client(client)


def messages_in(lis, seconds):
    stream = lis.streams['pressure']
    before = len(stream)
    lis.spin_for(seconds)
    return len(stream) - before


def test_use_sim_time_toggled_at_run_time_stays_near_real_time(launch_node, rclpy_context):
    node = launch_node('igp_sim.nodes.pump_node', '--ros-args', *ARGS)
    lis = Listener(rclpy_context, 'toggler', topics=('pressure',), diag_prefix='/pump_node')
    stream = lis.streams['pressure']
    try:
        assert lis.spin_until(lambda: len(stream) >= 5, 20), node.output()
        # true without any /clock: the node waits (sim time 0), it does not restart at 0
        set_use_sim_time(lis, True)
        lis.spin_for(0.3)
        assert messages_in(lis, 1.2) <= 1
        assert 'waiting for /clock' in status(lis)['message']
        set_use_sim_time(lis, False)  # back to system time, ~2 s later: skip, no catch-up
        burst = messages_in(lis, 2.0)
        assert 80 <= burst <= 100 + 10, burst  # 2 s at 50 messages/s, not a flood
        diag = status(lis)
        assert float(diag['lag_s']) < 0.2 and int(diag['samples_skipped']) > 0
        assert abs(float(diag['real_time_factor']) - 1.0) < 0.2

        # with a /clock at 1000 s: each switch restarts the stream on the new clock
        clock = lis.node.create_publisher(Clock, '/clock', 10)
        base = time.monotonic_ns()  # sim time runs at wall speed from 1000 s
        ticker = lis.node.create_timer(
            0.01, lambda: tick(clock, 1000 * 10**9 + time.monotonic_ns() - base))
        set_use_sim_time(lis, True)
        lis.spin_for(0.5)
        assert 10 <= messages_in(lis, 1.0) <= 60
        set_use_sim_time(lis, False)
        lis.spin_for(0.5)
        assert 40 <= messages_in(lis, 1.0) <= 60
        lis.node.destroy_timer(ticker)
        out = node.output()
        assert 'the clock switched to sim time (/clock): restarting the stream' in out
        assert 'the clock switched to system time: restarting the stream' in out
        starts = re.findall(r'stream started at clock t=(\d+)\.\d+ s', out)
        assert len(starts) == 3 and 1000 <= int(starts[1]) < 1010, starts
        diag = status(lis)
        assert diag['clock_source_changes'] == '2' and float(diag['lag_s']) < 0.2
    finally:
        lis.close()
        assert node.stop() == 0
