"""The closed loop in lockstep with use_sim_time, over real DDS: pump_node (circuit: orifice,
one process) driven by a /clock of this test, pressure_controller (in this process, one step
per delivery message) closing the loop on speed, and a load step on load_area. The pump's
pressure and delivery samples equal, bit for bit, an offline PressureStream run in closed loop
with the same PILaw: the loop is a function of the ticks alone."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Listener, tick
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from igp_sim.core.stream import PressureStream
from igp_sim.nodes.pi_control import PILaw, SampleMean, message_dt
from igp_sim.parameters import ModelParameters, spec

ROS_DOMAIN_ID = 78
RATE = 20_000.0  # the defaults: 20 kHz, 100 messages/s of 200 samples
N = 200
T0_NS = 100 * 10**9
TICK_NS = 10**7  # one message period per tick
TICKS = 20
LOAD_AT = 8  # the load step is sent after this tick
LOAD = 0.7 * spec('load_area').default
CONTROLLER = {'setpoint': 9e6, 'kp': 2e-6, 'ki': 1e-4, 'speed_min': 0.0, 'speed_max': 600.0,
              'speed_start': 157.08}


def offline() -> tuple[np.ndarray, np.ndarray]:
    """The loop without ROS: message m's outlet pressure gives the command that applies from
    sample (m + 1) N + 1 (it arrives at clock T0 + (m + 1) ticks), as does the load step sent
    after tick LOAD_AT."""
    stream = PressureStream(ModelParameters(circuit='orifice'), RATE)
    law = PILaw(CONTROLLER['kp'], CONTROLLER['ki'], CONTROLLER['speed_min'],
                CONTROLLER['speed_max'], output=CONTROLLER['speed_start'])
    mean = SampleMean()
    speed, area = spec('speed').default, spec('load_area').default
    command, last_t = None, None
    chunks = []
    for m in range(TICKS):
        pieces = [(1, False), (N - 1, True)] if m else [(N, False)]
        rows = []
        for count, changed in pieces:
            if changed:
                speed = command
                area = LOAD if m == LOAD_AT else area
            rows.append(stream.advance(count, speed, 0.0, 1e7, load_area=area))
        chunks += rows
        t = np.arange(m * N, (m + 1) * N) / RATE
        dt = message_dt(t, last_t)
        last_t = float(t[-1])
        mean.add(np.concatenate([c.outlet_pressure for c in rows]))
        command = law.step(CONTROLLER['setpoint'] - mean.take(), dt)
    p = np.concatenate([c.pressure_rows() for c in chunks])
    d = np.concatenate([c.delivery_rows() for c in chunks])
    p[:, 0] = d[:, 0] = np.arange(len(p)) / RATE
    return p, d


@pytest.fixture(scope='module')
def run(launch_node, rclpy_context):
    """One lockstep run of the loop: the pressure and delivery samples and the commands."""
    from igp_sim.nodes.pressure_controller import PressureController

    pump = launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', 'use_sim_time:=true',
                       '-p', 'circuit:=orifice')
    lis = Listener(rclpy_context, 'drive_driver', topics=('pressure', 'delivery'),
                   diag_prefix=None)
    controller = PressureController(context=rclpy_context, parameter_overrides=[
        Parameter('control_rate', value=0.0),
        *(Parameter(k, value=v) for k, v in CONTROLLER.items())])
    lis.executor.add_node(controller)
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    clock = lis.node.create_publisher(Clock, '/clock', qos)
    load = lis.node.create_publisher(Float64, 'load_area', qos)
    commands = []
    lis.node.create_subscription(Float64, 'speed', lambda m: commands.append(m.data), qos)
    try:
        assert lis.spin_until(lambda: clock.get_subscription_count() and
                              load.get_subscription_count() and
                              controller.publisher.get_subscription_count() >= 2 and
                              all(s.get_publisher_count() for s in lis.subs), 20)

        def started() -> bool:
            tick(clock, T0_NS)
            return 'stream started' in pump.output()

        assert lis.spin_until(started, 20), pump.output()
        delivery = lis.streams['delivery']
        for i in range(1, TICKS + 1):
            tick(clock, T0_NS + i * TICK_NS)
            assert lis.spin_until(lambda i=i: len(delivery) == i and len(commands) == i, 10), \
                pump.output()
            if i == LOAD_AT:
                load.publish(Float64(data=LOAD))
            # taken by the pump before the next tick (on loopback a command arrives in well
            # under a ms; wait_for_all_acked would wait for the writer's heartbeat, 3 s)
            lis.spin_for(0.15)
        return lis.rows('pressure'), lis.rows('delivery'), commands
    finally:
        lis.executor.remove_node(controller)
        controller.destroy_node()
        lis.close()
        assert pump.stop() == 0


def test_the_loop_in_lockstep_equals_the_offline_closed_loop(run):
    p, d, commands = run
    p_ref, d_ref = offline()
    assert p.shape == (TICKS * N, 4) and d.shape == (TICKS * N, 5)
    np.testing.assert_array_equal(d, d_ref)
    np.testing.assert_array_equal(p, p_ref)
    # the loop did something: the controller lowered the speed towards its setpoint, and the
    # load step moved the outlet pressure
    speed = np.diff(np.unwrap(d[:, 1])) * RATE
    assert speed[-1] < 0.95 * speed[0]
    assert commands[-2] == pytest.approx(speed[-1], rel=1e-9)  # (the last one is not due yet)
    before, after = d[LOAD_AT * N - 1, 4], d[(LOAD_AT + 2) * N, 4]
    assert after > before * 1.05
