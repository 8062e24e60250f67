"""pump_node's compiled publishing loop over real DDS (PumpRuntime in this process, 1 kHz
messages): the samples (pressure, volume and delivery) are those of the offline stream, bit for
bit, with the loop on or off, an input set while the loop runs applies from the first sample
after it was set, and a real transducer reads the same in the loop as in Python."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Listener
from rclpy.parameter import Parameter

from igp_sim.core import jit
from igp_sim.core.stream import PressureStream
from igp_sim.parameters import ModelParameters

ROS_DOMAIN_ID = 75
RATE = 20_000.0
N = 20
SPEED = 157.08


def offline(samples: int, change: tuple[int, float] | None = None) -> tuple[np.ndarray, ...]:
    """The first ``samples`` pressure, volume and delivery rows of pump_node's stream (speed
    switched at sample ``change[0]`` to ``change[1]``), computed as the node computes them."""
    stream = PressureStream(ModelParameters(), RATE)
    p, v, d = np.zeros((samples, 4)), np.zeros((samples, 5)), np.zeros((samples, 5))
    for first in range(0, samples, N):
        cut = first + N
        if change is not None and first < change[0] < first + N:
            cut = change[0]
        speed = SPEED if change is None or first < change[0] else change[1]
        stream.advance_rows(cut - first, speed, 0.0, 1e7, p[first:first + N],
                            v[first:first + N], 0, first, delivery_rows=d[first:first + N])
        if cut < first + N:
            stream.advance_rows(first + N - cut, change[1], 0.0, 1e7, p[first:first + N],
                                v[first:first + N], cut - first, cut,
                                delivery_rows=d[first:first + N])
    return p, v, d


@pytest.fixture(params=[True, False], ids=['compiled_loop', 'python'])
def runtime(request, rclpy_context):
    import rclpy

    from igp_sim.nodes.pump_runtime import PumpRuntime

    node = rclpy.create_node(f'loop_pump_{request.param}', context=rclpy_context,
                             parameter_overrides=[
                                 Parameter('sample_rate', value=RATE),
                                 Parameter('publish_rate', value=RATE / N),
                                 Parameter('compiled_loop', value=request.param)])
    rt = PumpRuntime(node)
    yield rt, request.param
    rt.destroy()
    node.destroy_node()


def test_samples_and_an_input_set_while_running(runtime, rclpy_context):
    rt, compiled = runtime
    lis = Listener(rclpy_context, f'loop_listener_{compiled}', topics=('pressure', 'volume'),
                   diag_prefix=None)
    try:
        assert lis.spin_until(lambda: all(s.get_publisher_count() for s in lis.subs), 10)
        rt.start()
        assert lis.spin_until(lambda: len(lis.streams['volume']) >= 150, 15)
        before = rt.due_now()
        rt.node.set_parameters([Parameter('speed', value=300.0)])
        after = rt.due_now()
        assert lis.spin_until(lambda: len(lis.streams['volume']) >= 300, 15)
        rt.stop()
        lis.spin_for(0.2)
        p, v = lis.rows('pressure'), lis.rows('volume')
        assert np.array_equal(p[:, 0], np.arange(len(p)) / RATE)  # every sample, in order
        # where the speed changed: the angle (mod 2 pi) steps by speed / rate
        step = np.mod(np.diff(p[:, 1]), 2 * np.pi)
        change = int(np.argmax(np.abs(step - 300.0 / RATE) < 1e-9)) + 1
        assert np.allclose(step[:change - 1], SPEED / RATE, rtol=1e-9, atol=1e-9)
        assert before <= change <= after  # from the first sample after it was set
        ref_p, ref_v, _ = offline(len(p), (change, 300.0))
        np.testing.assert_array_equal(p, ref_p)
        np.testing.assert_array_equal(v[:len(p)], ref_v[:len(v)])
        if compiled and jit.ENABLED:  # most messages came from the loop
            assert rt.loop_messages > 0.8 * rt.messages
        else:
            assert rt.loop_messages == 0
    finally:
        lis.node.destroy_node()


SENSOR = {'sensor_bandwidth': 1500.0, 'sensor_damping': 0.6, 'sensor_noise': 2e4,
          'sensor_seed': 5, 'sensor_resolution': 500.0, 'sensor_offset': 3e3,
          'sensor_gain': 1.02}


def run_with_speed_step(rt, lis, topic: str) -> tuple[np.ndarray, int]:
    """Start ``rt``, receive 150 messages on ``topic``, set the speed to 300 rad/s, receive
    150 more and stop: the received rows (their t checked to be the sample grid from 0) and
    the index of the first sample at the new speed.
    """
    assert lis.spin_until(lambda: all(s.get_publisher_count() for s in lis.subs), 10)
    rt.start()
    assert lis.spin_until(lambda: len(lis.streams[topic]) >= 150, 15)
    rt.node.set_parameters([Parameter('speed', value=300.0)])
    assert lis.spin_until(lambda: len(lis.streams[topic]) >= 300, 15)
    rt.stop()
    lis.spin_for(0.2)
    rows = lis.rows(topic)
    assert np.array_equal(rows[:, 0], np.arange(len(rows)) / RATE)
    step = np.mod(np.diff(rows[:, 1]), 2 * np.pi)
    return rows, int(np.argmax(np.abs(step - 300.0 / RATE) < 1e-9)) + 1


@pytest.mark.parametrize('compiled', [True, False], ids=['compiled_loop', 'python'])
def test_a_transducer_reads_the_same_in_the_loop_and_in_python(compiled, rclpy_context):
    """With a real transducer (filter, noise, quantisation, gain and offset) the loop runs it
    itself: the readings are the instrument's, bit for bit, across a speed change that sends
    the stream back to Python and the loop taking over again (the filter state carried)."""
    import rclpy

    from igp_sim.instrument import Instrument, TransducerSettings
    from igp_sim.nodes.pump_node import build_runtime

    node = rclpy.create_node(f'sensor_pump_{compiled}', context=rclpy_context,
                             parameter_overrides=[
                                 Parameter('sample_rate', value=RATE),
                                 Parameter('publish_rate', value=RATE / N),
                                 Parameter('compiled_loop', value=compiled),
                                 *(Parameter(k, value=v) for k, v in SENSOR.items())])
    rt = build_runtime(node)
    lis = Listener(rclpy_context, f'sensor_listener_{compiled}', topics=('pressure',),
                   diag_prefix=None)
    try:
        p, change = run_with_speed_step(rt, lis, 'pressure')
        ref = offline(len(p), (change, 300.0))[0]
        instrument = Instrument(TransducerSettings.from_parameters(SENSOR), RATE)
        for first in range(0, len(p), N):
            ref[first:first + N, 2:4] = instrument.process(first, ref[first:first + N, 2:4])
        np.testing.assert_array_equal(p, ref)
        assert np.all(np.fmod(p[:, 2:4], 500.0) == 0.0)  # readings, not pressures
        if compiled and jit.ENABLED:
            assert rt.loop_messages > 0.8 * rt.messages
        else:
            assert rt.loop_messages == 0
    finally:
        lis.node.destroy_node()
        rt.destroy()
        node.destroy_node()


def test_a_reading_taken_as_use_sim_time_switches_is_read_again(rclpy_context):
    """The sim-time flag is read before the clock; if the switch falls between the two, the
    reading is of the other clock: it must not count as a jump (two restarts), only be
    taken again."""
    import rclpy

    from igp_sim.nodes.pump_runtime import PumpRuntime

    node = rclpy.create_node('switch_pump', context=rclpy_context, parameter_overrides=[
        Parameter('sample_rate', value=RATE), Parameter('publish_rate', value=RATE / N)])
    rt = PumpRuntime(node)  # not started: the test calls the production step itself
    try:
        clock = node.get_clock()
        rt.step(clock.handle, False, clock)  # the stream starts on system time
        assert rt.producer.clock.grid is not None and rt.producer.clock.jumps_back == 0

        class SwitchingHandle:  # use_sim_time set just before the clock is read
            def get_now(self):
                clock._set_ros_time_is_active(True)
                return type('Time', (), {'nanoseconds': 5_000_000_000})()

        assert rt.step(SwitchingHandle(), False, clock) == 0.0  # read again at once
        assert rt.producer.clock.jumps_back == 0 and rt.producer.clock.source_changes == 0
        clock._set_ros_time_is_active(False)
    finally:
        rt.destroy()
        node.destroy_node()


@pytest.mark.parametrize('compiled', [True, False], ids=['compiled_loop', 'python'])
def test_delivery_is_the_offline_streams_on_both_paths(compiled, rclpy_context):
    """The delivery message (a third message of the compiled loop, the same rcl call) holds
    the stream's delivery rows, bit for bit, across a speed change."""
    import rclpy

    from igp_sim.nodes.pump_runtime import PumpRuntime

    node = rclpy.create_node(f'delivery_pump_{compiled}', context=rclpy_context,
                             parameter_overrides=[
                                 Parameter('sample_rate', value=RATE),
                                 Parameter('publish_rate', value=RATE / N),
                                 Parameter('compiled_loop', value=compiled)])
    rt = PumpRuntime(node)
    lis = Listener(rclpy_context, f'delivery_listener_{compiled}', topics=('delivery',),
                   diag_prefix=None)
    try:
        d, change = run_with_speed_step(rt, lis, 'delivery')
        assert lis.msgs['delivery'][0].layout.dim[1].label == \
            't,angle,flow,torque,outlet_pressure'
        ref_d = offline(len(d), (change, 300.0))[2]
        np.testing.assert_array_equal(d, ref_d)
        assert np.isfinite(d).all() and (d[:, 2] > 0).all()
        if compiled and jit.ENABLED:  # the loop published them
            assert rt.loop_messages > 0.5 * rt.messages
    finally:
        lis.node.destroy_node()
        rt.destroy()
        node.destroy_node()


def test_without_delivery_there_is_no_delivery_topic_and_the_same_pressures(rclpy_context):
    """publish_delivery false: no delivery publisher, the stream computes no flow or torque
    (the pairs nobody reports are frozen), and pressure and volume are those of the stream
    with delivery, at constant speed, from the compiled loop."""
    import rclpy

    from igp_sim.nodes.pump_runtime import PumpRuntime

    node = rclpy.create_node('no_delivery_pump', context=rclpy_context, parameter_overrides=[
        Parameter('sample_rate', value=RATE), Parameter('publish_rate', value=RATE / N),
        Parameter('publish_delivery', value=False)])
    rt = PumpRuntime(node)
    lis = Listener(rclpy_context, 'no_delivery_listener', topics=('pressure', 'volume'),
                   diag_prefix=None)
    try:
        assert rt.delivery is None
        assert lis.spin_until(lambda: all(s.get_publisher_count() for s in lis.subs), 10)
        rt.start()
        assert lis.spin_until(lambda: len(lis.streams['volume']) >= 150, 15)
        rt.stop()
        lis.spin_for(0.2)
        assert node.count_publishers('delivery') == 0 and not rt.producer.stream.delivery
        p, v = lis.rows('pressure'), lis.rows('volume')
        ref_p, ref_v, _ = offline(len(p))
        np.testing.assert_allclose(p, ref_p, rtol=1e-9, atol=1e-3)
        np.testing.assert_allclose(v[:len(p)], ref_v[:len(v)], rtol=1e-12, atol=0)
        if jit.ENABLED:
            assert rt.loop_messages > 0.8 * rt.messages
    finally:
        lis.node.destroy_node()
        rt.destroy()
        node.destroy_node()
