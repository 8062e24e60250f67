"""pump_node with use_sim_time driven in lockstep by a test node publishing /clock and inputs:
two runs are bit-identical, and equal a PressureStream driven offline with the same inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import Listener
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters

ROS_DOMAIN_ID = 62
RATE = 20_000.0  # the defaults: 20 kHz, 100 messages/s of 200 samples
N = 200
T0_NS = 100 * 10**9  # the driver's clock starts at 100 s
TICK_NS = 10**7  # and moves by one message period per tick
TICKS = 12
#: inputs sent after the node has published this many messages: (topic, value)
INPUTS = {5: [('speed', 300.0)], 8: [('speed', math.nan), ('outlet_pressure', 5e6)]}


def drive(launch_node, context, name):
    """One lockstep run; the pressure and volume samples (M x 4, M x 5)."""
    node = launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', 'use_sim_time:=true')
    lis = Listener(context, name, topics=('pressure', 'volume'), diag_prefix=None)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    clock = lis.node.create_publisher(Clock, '/clock', qos)
    pubs = {topic: lis.node.create_publisher(Float64, topic, qos)
            for topic in ('speed', 'outlet_pressure')}
    try:
        assert lis.spin_until(lambda: clock.get_subscription_count() and all(
            p.get_subscription_count() for p in pubs.values()) and all(
            s.get_publisher_count() for s in lis.subs), 20)

        def tick(ns):
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
            clock.publish(msg)

        for _ in range(5):  # hold the start time until the node has surely seen it
            tick(T0_NS)
            lis.spin_for(0.05)
        stream = lis.streams['pressure']
        for i in range(1, TICKS + 1):
            tick(T0_NS + i * TICK_NS)
            assert lis.spin_until(lambda i=i: len(stream) == i and
                                  len(lis.streams['volume']) == i, 10), node.output()
            for topic, value in INPUTS.get(i, ()):
                pubs[topic].publish(Float64(data=value))
                assert pubs[topic].wait_for_all_acked()
            if i in INPUTS:
                lis.spin_for(0.1)  # received before the next tick
        lis.spin_for(0.1)
        assert len(stream) == TICKS  # nothing published beyond the clock
        return lis.rows('pressure'), lis.rows('volume')
    finally:
        lis.close()
        assert node.stop() == 0


@pytest.fixture(scope='module')
def runs(launch_node, rclpy_context):
    return [drive(launch_node, rclpy_context, f'driver{k}') for k in range(2)]


def offline():
    """The same samples from a PressureStream: an input received at clock time T applies
    from the first sample after T; the node advances message by message."""
    stream = PressureStream(ModelParameters(), RATE, start_time=T0_NS * 1e-9)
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
    return p, v


def test_two_lockstep_runs_are_bit_identical(runs):
    (p0, v0), (p1, v1) = runs
    assert p0.shape == (TICKS * N, 4) and v0.shape == (TICKS * N, 5)
    assert p0.tobytes() == p1.tobytes()
    assert v0.tobytes() == v1.tobytes()


def test_samples_lie_on_the_exact_grid(runs):
    t = runs[0][0][:, 0]
    np.testing.assert_array_equal(t, T0_NS * 1e-9 + np.arange(len(t)) * (1.0 / RATE))
    np.testing.assert_allclose(np.diff(t), 1.0 / RATE, rtol=0, atol=1e-12)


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
