"""pump_node with use_sim_time driven in lockstep by a test node publishing /clock and inputs:
two runs (two nodes at once, each in a namespace of its own, on one clock) are bit-identical,
and equal a PressureStream driven offline with the same inputs; t counts from the stream
start, also after a restart when the clock jumps back. With transducer noise, a filter, a
resolution and faults (from the command line and set at run time) the runs are bit-identical
too, and equal the offline stream through the same Instrument. The four runs (two plain, two
with the instrument) share one clock and one start-up."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from conftest import Listener, hold_clock, tick
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from igp_sim.core.stream import PressureStream
from igp_sim.instrument import Instrument, TransducerSettings, parse_faults
from igp_sim.parameters import ModelParameters

ROS_DOMAIN_ID = 62
RATE = 20_000.0  # the defaults: 20 kHz, 100 messages/s of 200 samples
N = 200
T0_NS = 100 * 10**9  # the driver's clock starts at 100 s
TICK_NS = 10**7  # and moves by one message period per tick
TICKS = 12
#: inputs sent after the node has published this many messages: (topic, value)
INPUTS = {5: [('speed', 300.0)], 8: [('speed', math.nan), ('outlet_pressure', 5e6)]}
#: the bench instrument's runs: transducer settings and faults from the command line, and a
#: new fault list set through the parameter service after this many messages
SENSOR = {'sensor_noise': 1e5, 'sensor_seed': 7, 'sensor_bandwidth': 3000.0,
          'sensor_resolution': 1000.0, 'sensor_p2_bandwidth': 800.0}
FAULTS = ('[{channel: p1, kind: stuck, start: 0.02, duration: 0.015}, '
          '{channel: p2, kind: spike, value: 1e6, rate: 500}, '
          '{name: over, channel: p1, kind: offset, value: 1e6, trigger: p1, above: 6e7, '
          'start: 0.04, duration: 0.002}, '
          '{name: flaky, channel: p2, kind: offset, value: -2e5, start: 0.03, period: 0.01, '
          'duty: 0.3}]')
FAULTS_AT = (6, '[{channel: both, kind: drift, value: 1e7}, {channel: p2, kind: noise, '
                'value: 5e4, start: 0.09}]')


def set_faults(lis, namespace, text):
    """Set ``faults`` of the pump_node in ``namespace`` through its parameter service; wait
    for the answer."""
    client = lis.node.create_client(SetParameters, f'{namespace}/pump_node/set_parameters')
    try:
        assert client.wait_for_service(timeout_sec=10)
        pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=text)
        future = client.call_async(SetParameters.Request(
            parameters=[Parameter(name='faults', value=pv)]))
        assert lis.spin_until(future.done, 10)
        assert future.result().results[0].successful, future.result().results[0].reason
    finally:
        lis.node.destroy_client(client)


def drive(launch_node, context, name):
    """Four lockstep runs at once, on one /clock and sent the same inputs: two pump_nodes with
    the defaults (namespaces /NAME0, /NAME1) and two with the transducer settings and faults
    above (/NAME2, /NAME3), each started by itself; the pressure and volume samples of each
    (M x 4, M x 5), the plain runs first."""
    plain = ['-p', 'use_sim_time:=true']
    bench = [*plain, *(a for k, v in SENSOR.items() for a in ('-p', f'{k}:={v}')),
             '-p', f"faults:='{FAULTS}'"]
    spaces = [f'/{name}{k}' for k in range(4)]
    benches = spaces[2:]
    nodes = [launch_node('igp_sim.nodes.pump_node', '--ros-args',
                         *(bench if space in benches else plain), '-r', f'__ns:={space}',
                         ready=None) for space in spaces]
    for node in nodes:
        node.wait_for('ready:')
    lis = Listener(context, name, topics=tuple(f'{space}/{topic}' for space in spaces
                                               for topic in ('pressure', 'volume')),
                   diag_prefix=None)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    clock = lis.node.create_publisher(Clock, '/clock', qos)
    pubs = {topic: [lis.node.create_publisher(Float64, f'{space}/{topic}', qos)
                    for space in spaces] for topic in ('speed', 'outlet_pressure')}
    try:
        assert lis.spin_until(lambda: clock.get_subscription_count() >= len(spaces) and all(
            p.get_subscription_count() for ps in pubs.values() for p in ps) and all(
            s.get_publisher_count() for s in lis.subs), 20)

        def started() -> bool:  # each stream starts at the first clock time it reads
            tick(clock, T0_NS)
            return all('stream started' in node.output() for node in nodes)

        assert lis.spin_until(started, 20), [node.output() for node in nodes]
        streams = list(lis.streams.values())
        for i in range(1, TICKS + 1):
            tick(clock, T0_NS + i * TICK_NS)
            assert lis.spin_until(lambda i=i: all(len(s) == i for s in streams), 10), \
                [node.output() for node in nodes]
            sent = []
            for topic, value in INPUTS.get(i, ()):
                for pub in pubs[topic]:
                    pub.publish(Float64(data=value))
                    sent.append(pub)
            # every subscriber has them: a writer learns it at its next heartbeat (Fast DDS
            # sends one every 3 s), so all are sent before the first wait
            assert all(pub.wait_for_all_acked() for pub in sent)
            if i == FAULTS_AT[0]:
                for space in benches:
                    set_faults(lis, space, FAULTS_AT[1])
            if i in INPUTS or i == FAULTS_AT[0]:
                lis.spin_for(0.1)  # received before the next tick
        lis.spin_for(0.1)
        assert all(len(s) == TICKS for s in streams)  # nothing published beyond the clock
        for node in nodes:  # the clock time of t = 0, logged once
            starts = re.findall(r'stream started at clock t=(\S+) s', node.output())
            assert starts == ['100.000000000'], node.output()
        return [(lis.rows(f'{space}/pressure'), lis.rows(f'{space}/volume'))
                for space in spaces]
    finally:
        lis.close()
        for node in nodes:
            assert node.stop() == 0


@pytest.fixture(scope='module')
def all_runs(launch_node, rclpy_context):
    return drive(launch_node, rclpy_context, 'driver')


@pytest.fixture(scope='module')
def runs(all_runs):
    """The two runs with the defaults."""
    return all_runs[:2]


@pytest.fixture(scope='module')
def bench_runs(all_runs):
    """The two runs with the transducer settings and faults."""
    return all_runs[2:]


def offline():
    """The same samples from a PressureStream: an input received at clock time T applies
    from the first sample after T; the node advances message by message. Its t is the node's:
    k / RATE, s since the stream start."""
    stream = PressureStream(ModelParameters(), RATE)
    inputs = {'speed': 157.08, 'inlet_pressure': 0.0, 'outlet_pressure': 1e7}
    events = {}  # sample index -> changes
    for i, changes in INPUTS.items():
        index = i * N + 1  # due at clock T0 + i ticks: samples 0 .. i*N
        events[index] = {k: v for k, v in changes if math.isfinite(v)}
    chunks = []
    for m in range(TICKS):
        k = m * N
        cuts = sorted(j for j in events if k < j < k + N)
        for a, b in zip([k, *cuts], [*cuts, k + N]):
            inputs.update(events.get(a, {}))
            chunks.append(stream.advance(b - a, inputs['speed'], inputs['inlet_pressure'],
                                         inputs['outlet_pressure']))
    p = np.concatenate([c.pressure_rows() for c in chunks])
    v = np.concatenate([c.volume_rows() for c in chunks])
    p[:, 0] = v[:, 0] = np.arange(len(p)) / RATE
    return p, v


def test_two_lockstep_runs_are_bit_identical(runs):
    (p0, v0), (p1, v1) = runs
    assert p0.shape == (TICKS * N, 4) and v0.shape == (TICKS * N, 5)
    assert p0.tobytes() == p1.tobytes()
    assert v0.tobytes() == v1.tobytes()


def test_samples_lie_on_the_exact_grid(runs):
    p, v = runs[0]
    t = p[:, 0]
    # sample k: t = k / RATE exactly, s since the stream start (clock T0), first t = 0
    np.testing.assert_array_equal(t, np.arange(len(t)) / RATE)
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(v[:, 0], t)


def test_equals_the_offline_stream(runs):
    p, v = runs[0]
    p_ref, v_ref = offline()
    # the first cycle (one revolution = 800 samples at 157.08 rad/s) at constant speed
    cycle = round(2 * math.pi / 157.08 * RATE)
    assert cycle < 5 * N
    np.testing.assert_array_equal(p[:cycle], p_ref[:cycle])
    # and everything after the speed step and the rejected / accepted inputs
    np.testing.assert_array_equal(p, p_ref)
    np.testing.assert_array_equal(v, v_ref)
    for cell in (2, 3):  # the pressures are not all NaN: the comparison means something
        assert np.isfinite(p[:, cell]).sum() > len(p) // 4


def test_speed_step_applies_from_the_sample_after_its_arrival(runs):
    p = runs[0][0]
    w = np.diff(np.unwrap(p[:, 1])) * RATE
    step = 5 * N  # arrived at clock T0 + 5 ticks = the time of sample 5 N
    np.testing.assert_allclose(w[:step], 157.08, rtol=1e-9)
    np.testing.assert_allclose(w[step:], 300.0, rtol=1e-9)


def test_clock_jump_back_restarts_the_stream_from_t_0(launch_node, rclpy_context):
    """A clock that jumps back by more than a publish period restarts the stream at the new
    time: logged, counted, t from 0 again, and stream_start_s is the new start."""
    node = launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', 'use_sim_time:=true')
    lis = Listener(rclpy_context, 'jumper', topics=('pressure',), diag_prefix='/pump_node')
    clock = lis.node.create_publisher(
        Clock, '/clock', QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    stream = lis.streams['pressure']
    jump_ns = T0_NS // 2  # 50 s
    try:
        assert lis.spin_until(lambda: clock.get_subscription_count() and all(
            s.get_publisher_count() for s in lis.subs), 20)
        hold_clock(lis, clock, node, T0_NS)
        for i in (1, 2):
            tick(clock, T0_NS + i * TICK_NS)
            assert lis.spin_until(lambda i=i: len(stream) == i, 10), node.output()
        hold_clock(lis, clock, node, jump_ns)  # back by 50 s: the stream restarts there
        for i in (1, 2):
            tick(clock, jump_ns + i * TICK_NS)
            assert lis.spin_until(lambda i=i: len(stream) == 2 + i, 10), node.output()
        lis.spin_for(0.1)
        assert len(stream) == 4
        t = np.concatenate([rows[:, 0] for _, _, rows in stream])
        grid = np.arange(2 * N) / RATE
        np.testing.assert_array_equal(t, np.concatenate([grid, grid]))
        out = node.output()
        assert re.findall(r'stream started at clock t=(\S+) s', out) == [
            '100.000000000', '50.000000000'], out
        assert 'the clock jumped back by 50.020000 s: restarting the stream' in out
        for _ in range(2):  # a status surely sent after the last tick
            count = len(lis.diagnostics)
            assert lis.spin_until(lambda count=count: len(lis.diagnostics) > count, 5)
        diag = lis.last_diagnostic()
        assert diag['stream_start_s'] == '50.000000000'
        assert diag['clock_jumps'] == '1'
        assert diag['sim_time_s'] == '50.020000000'
        # lag = clock 50.02 s - (start 50 s + t of the last sample, 399 / RATE)
        assert abs(float(diag['lag_s']) - 1.0 / RATE) < 1e-12
    finally:
        lis.close()
        assert node.stop() == 0


def test_bench_runs_with_noise_and_faults_are_bit_identical(bench_runs):
    (p0, v0), (p1, v1) = bench_runs
    assert p0.shape == (TICKS * N, 4)
    assert p0.tobytes() == p1.tobytes()
    assert v0.tobytes() == v1.tobytes()


def test_bench_run_equals_the_offline_stream_through_the_instrument(bench_runs):
    p, v = bench_runs[0]
    p_ref, v_ref = offline()
    np.testing.assert_array_equal(v, v_ref)  # the volumes are not touched
    np.testing.assert_array_equal(p[:, :2], p_ref[:, :2])
    settings = TransducerSettings.from_parameters(SENSOR)
    instrument = Instrument(settings, RATE, parse_faults(FAULTS))
    due = FAULTS_AT[0] * N + 1  # set at clock T0 + 6 ticks: from the first sample after it
    instrument.schedule(due, faults=parse_faults(FAULTS_AT[1], due / RATE))
    expected = np.concatenate([instrument.process(k, p_ref[k:k + N, 2:])
                               for k in range(0, len(p_ref), N)])
    np.testing.assert_array_equal(p[:, 2:], expected)
    # the triggered offset started on the first sample above 60 MPa from t = 0.04 s
    over = [e.index for e in instrument.take_events() if e.name == 'over']
    first = 800 + int(np.flatnonzero(p_ref[800:, 2] > 6e7)[0])
    assert over == [first, first + 39]
    # and the faults did act: p1 stuck for 0.015 s from t = 0.02, the drift from the set
    stuck = p[400:700, 2]
    assert np.all(stuck == stuck[0]) and p[399, 2] != stuck[0] and p[700, 2] != stuck[0]
    drift = p[due:, 2:] - p_ref[due:, 2:]
    assert np.mean(drift[-N:]) > 1e7 * (len(p) - N - due) / RATE - 3e4
