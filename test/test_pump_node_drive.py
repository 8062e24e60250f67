"""pump_node as the plant of a drive, over real DDS on loopback: the delivery topic (layout,
sample grid and timing of pressure), load_area as a topic (hostile values refused with the
table's range), outlet_pressure ignored with a warning in the orifice circuit, and
pressure_controller (in this process) holding the outlet pressure through a load step. One
pump_node process (circuit: orifice) serves the whole module."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import Listener
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from igp_sim.parameters import spec

ROS_DOMAIN_ID = 77
RATE = 5000.0
N = 100  # samples per message at 50 messages/s
LOAD = 3.0e-6  # m^2: the load orifice's area at the start


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.pump_node', '--ros-args', '-p', f'sample_rate:={RATE}',
                       '-p', f'publish_rate:={RATE / N}', '-p', 'circuit:=orifice',
                       '-p', f'load_area:={LOAD}', '-p', 'speed:=120.0')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'drive_listener', topics=('pressure', 'delivery'),
                   diag_prefix='/pump_node')
    assert lis.spin_until(lambda: min(len(s) for s in lis.streams.values()) >= 5, 20), \
        node.output()
    yield lis
    lis.close()


@pytest.fixture(scope='module')
def inputs(listener):
    pubs = {name: listener.node.create_publisher(Float64, name, 10)
            for name in ('speed', 'outlet_pressure', 'load_area')}
    assert listener.spin_until(lambda: all(p.get_subscription_count() for p in pubs.values()))
    return pubs


def newest(listener, topic, seconds):
    """The samples of the last ``seconds`` of stream time received on ``topic``."""
    rows = listener.rows(topic)
    return rows[rows[:, 0] > rows[-1, 0] - seconds]


def wait_stream(listener, seconds):
    """Spin for ``seconds``, and until as much stream time has come on delivery (so that a
    backlog taken first does not shorten the wait)."""
    stream = listener.streams['delivery']
    t1 = stream[-1][2][-1, 0] + seconds
    listener.spin_for(seconds)
    assert listener.spin_until(lambda: stream[-1][2][-1, 0] >= t1, 10 + 2 * seconds)


def test_delivery_has_the_layout_grid_and_timing_of_pressure(listener):
    listener.spin_for(1.0)
    msg = listener.msgs['delivery'][0]
    dims = msg.layout.dim
    assert [(d.label, d.size, d.stride) for d in dims] == [
        ('sample', N, N * 5), ('t,angle,flow,torque,outlet_pressure', 5, 5)]
    assert msg.layout.data_offset == 0 and len(msg.data) == N * 5
    p, d = listener.rows('pressure'), listener.rows('delivery')
    t = d[:, 0]
    np.testing.assert_array_equal(t, (round(t[0] * RATE) + np.arange(len(t))) / RATE)
    start = int(np.searchsorted(p[:, 0], t[0]))
    n = min(len(p) - start, len(d))
    np.testing.assert_array_equal(p[start:start + n, :2], d[:n, :2])  # the same samples
    assert np.isfinite(d[:, 2:]).all()
    assert (d[:, 2] > 0).all() and (d[:, 4] > 0).all()  # pumping into a loaded outlet
    # each delivery message goes out with its pressure message (received within 20 ms)
    first_t = {round(r[0, 0] * RATE): at for at, _, r in listener.streams['pressure']}
    gaps = [at - first_t[round(r[0, 0] * RATE)] for at, _, r in listener.streams['delivery']
            if round(r[0, 0] * RATE) in first_t]
    assert len(gaps) > 30 and np.median(np.abs(gaps)) < 0.02


def test_hostile_load_areas_are_refused_with_the_tables_range(listener, inputs, node):
    bad = [math.nan, math.inf, -math.inf, -1e-6, 1.0]
    before = len(node.output())
    for value in bad:
        inputs['load_area'].publish(Float64(data=value))
    wait_stream(listener, 0.5)
    assert listener.spin_until(lambda: listener.diagnostics and
                               int(listener.last_diagnostic()['rejected_load_area']) == len(bad))
    diag = listener.last_diagnostic()
    assert float(diag['load_area_m2']) == LOAD  # the last good value stays in force
    out = node.output()[before:]
    row = spec('load_area')
    assert f"load_area: rejected nan: parameter 'load_area': invalid value nan (not finite); " \
           f'valid: {row.valid_text}' in out, out
    assert f'keeping {LOAD:g} m^2' in out
    assert node.proc.poll() is None
    d = newest(listener, 'delivery', 0.3)
    assert np.isfinite(d[:, 2:]).all()


def test_outlet_pressure_does_not_set_the_orifice_circuits_pressure(listener, inputs, node):
    wait_stream(listener, 0.3)
    steady = newest(listener, 'delivery', 0.2)[:, 4].mean()
    for _ in range(3):
        inputs['outlet_pressure'].publish(Float64(data=2e6))
    wait_stream(listener, 0.4)
    after = newest(listener, 'delivery', 0.2)[:, 4].mean()
    assert after == pytest.approx(steady, rel=0.02)
    out = node.output()
    assert 'does not set the outlet pressure with circuit: orifice' in out
    assert out.count('does not set the outlet pressure') == 1  # throttled
    listener.spin_for(1.1)  # (past the throttle's interval) a parameter set says so too
    assert node_set(listener, 'outlet_pressure', 3e6).successful
    assert listener.spin_until(lambda: 'parameter outlet_pressure = 3e+06 does not set the '
                               'outlet pressure' in node.output(), 5), node.output()
    wait_stream(listener, 0.3)
    assert newest(listener, 'delivery', 0.2)[:, 4].mean() == pytest.approx(steady, rel=0.02)


def node_set(listener, name, value):
    """Set one double parameter of the pump through its service; the SetParametersResult."""
    from rcl_interfaces.msg import Parameter as Param
    from rcl_interfaces.msg import ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request = SetParameters.Request(parameters=[Param(name=name, value=pv)])
    return listener.call(SetParameters, '/pump_node/set_parameters', request).results[0]


def test_the_controller_brings_the_outlet_pressure_back_after_a_load_step(
        listener, inputs, rclpy_context, tmp_path):
    """pressure_controller and recorder_node in this process, on the listener's executor;
    the recording read back with the mcap library."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from igp_sim.nodes.pressure_controller import PressureController
    from igp_sim.nodes.recorder_node import RecorderNode

    setpoint = 8e6
    output = tmp_path / 'drive.mcap'
    recorder = RecorderNode(context=rclpy_context, parameter_overrides=[
        Parameter('output', value=str(output)),
        Parameter('topics', value=['delivery', 'speed', 'pressure', 'load_area'])])
    controller = PressureController(context=rclpy_context, parameter_overrides=[
        Parameter('setpoint', value=setpoint), Parameter('control_rate', value=RATE / N)])
    for extra in (recorder, controller):
        listener.executor.add_node(extra)
    try:
        wait_stream(listener, 2.0)
        held = newest(listener, 'delivery', 0.4)
        assert held[:, 4].mean() == pytest.approx(setpoint, rel=0.03)
        speed_before = np.diff(np.unwrap(held[:, 1])).mean() * RATE
        inputs['load_area'].publish(Float64(data=LOAD * 0.7))  # less load: the pressure rises
        wait_stream(listener, 2.0)
        back = newest(listener, 'delivery', 0.4)
        assert back[:, 4].mean() == pytest.approx(setpoint, rel=0.03)
        speed_after = np.diff(np.unwrap(back[:, 1])).mean() * RATE
        # the orifice passes 0.7 of the flow at the same pressure: the speed follows
        assert speed_after / speed_before == pytest.approx(0.7, rel=0.1)
        rows = listener.rows('delivery')
        step = rows[(rows[:, 0] > held[-1, 0])]
        assert step[:, 4].max() > 1.05 * setpoint  # the step did disturb it
    finally:
        listener.executor.remove_node(controller)
        controller.destroy_node()
        paths = recorder.finish()
        listener.executor.remove_node(recorder)
        recorder.destroy_node()
        inputs['load_area'].publish(Float64(data=LOAD))
    assert paths == [str(output)]
    with open(output, 'rb') as f:
        decoded: dict[str, list] = {}
        for _, channel, _, msg in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    assert {'/delivery', '/speed', '/pressure', '/load_area'} <= decoded.keys()
    assert decoded['/delivery'][0].layout.dim[1].label == 't,angle,flow,torque,outlet_pressure'
    recorded = np.concatenate([np.asarray(m.data).reshape(-1, 5) for m in decoded['/delivery']])
    np.testing.assert_array_equal(np.diff(np.round(recorded[:, 0] * RATE)), 1.0)  # gap-free
    received = listener.rows('delivery')
    at = np.searchsorted(received[:, 0], recorded[0, 0])
    np.testing.assert_array_equal(received[at:at + len(recorded)], recorded[:len(received) - at])
    commands = [m.data for m in decoded['/speed']]
    assert len(commands) > 100 and max(commands) <= 600.0  # at control_rate, within its limits
    assert [m.data for m in decoded['/load_area']][:1] == [LOAD * 0.7]


def test_the_controller_refuses_hostile_parameters_and_messages(listener, rclpy_context):
    """A controller of its own namespace (no pump there): bad sets are refused naming what is
    allowed, malformed delivery messages are ignored, and the command is held meanwhile."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from igp_sim.nodes.pressure_controller import PressureController

    controller = PressureController(context=rclpy_context, namespace='/hostile',
                                    parameter_overrides=[Parameter('speed_start', value=90.0)])
    listener.executor.add_node(controller)
    speeds = []
    sub = listener.node.create_subscription(Float64, '/hostile/speed',
                                            lambda m: speeds.append(m.data), 10)
    bad = listener.node.create_publisher(Float64MultiArray, '/hostile/delivery', 10)
    try:
        for name, value, words in (('speed_min', 700.0, 'must be below speed_max'),
                                   ('kp', -1.0, 'Max: 1.0'),  # (rclpy's descriptor check)
                                   ('setpoint', math.nan, 'nan'),
                                   ('control_rate', 10.0, 'read-only')):
            result = controller.set_parameters([Parameter(name, value=value)])[0]
            assert not result.successful and words in result.reason, (name, result.reason)
        assert controller.set_parameters([Parameter('speed_max', value=80.0)])[0].successful
        assert listener.spin_until(lambda: bad.get_subscription_count() and len(speeds) > 3)
        layouts = [
            ([MultiArrayDimension(label='sample', size=2, stride=10),
              MultiArrayDimension(label='t,angle,flow,torque', size=4, stride=4)], [0.0] * 8),
            ([MultiArrayDimension(label='sample', size=9, stride=45),
              MultiArrayDimension(label='t,angle,flow,torque,outlet_pressure', size=5,
                                  stride=5)], [1.0] * 10),
            ([], [5.0] * 3)]
        for dims, data in layouts:
            msg = Float64MultiArray(data=data)
            msg.layout.dim = dims
            bad.publish(msg)
        listener.spin_for(0.3)
        assert controller.measurement.take() is None  # nothing taken from them
        assert set(speeds[-5:]) == {80.0}  # speed_start, clipped to the new limit, held
    finally:
        listener.node.destroy_subscription(sub)
        listener.node.destroy_publisher(bad)
        listener.executor.remove_node(controller)
        controller.destroy_node()


def test_the_controller_params_file_equals_its_table():
    from pathlib import Path

    from igp_sim.nodes.pressure_controller import params_file

    path = Path(__file__).resolve().parent.parent / 'config' / 'controller.yaml'
    assert path.read_text() == params_file(), \
        'config/controller.yaml is stale: regenerate it (see its header)'


def test_drive_launch_file_runs_the_orifice_circuit_and_records_the_loop():
    """Without the launch package: the file's Node actions, read from its syntax tree (the
    arguments and executables are checked for every launch file in test_package.py)."""
    import ast
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / 'launch' / 'drive.launch.py'
    tree = ast.parse(path.read_text())
    nodes = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', None) == 'Node':
            keywords = {k.arg: k.value for k in call.keywords}
            nodes[keywords['executable'].value] = ast.unparse(keywords['parameters'])
    assert set(nodes) == {'pump_node', 'pressure_controller', 'recorder_node'}
    assert "'circuit': 'orifice'" in nodes['pump_node']
    assert all("'use_sim_time': use_sim_time" in text for text in nodes.values())
    recorded = next(n.value for n in ast.walk(tree) if isinstance(n, ast.Assign) and
                    getattr(n.targets[0], 'id', None) == 'RECORDED')
    assert {e.value for e in recorded.elts} >= {'delivery', 'speed', 'pressure'}
    assert "'topics': RECORDED" in nodes['recorder_node']


def test_with_control_rate_zero_the_controller_steps_once_per_message_over_its_stream_time(
        listener, rclpy_context):
    """One speed per delivery message, the PI law with dt the message's stream time: a
    function of the messages alone (what makes the loop repeat in lockstep)."""
    from std_msgs.msg import Float64MultiArray

    from igp_sim.nodes.array_publisher import layout
    from igp_sim.nodes.pi_control import PILaw
    from igp_sim.nodes.pressure_controller import PressureController

    values = {'setpoint': 9e6, 'kp': 2e-6, 'ki': 1e-4, 'speed_min': 0.0, 'speed_max': 600.0,
              'speed_start': 150.0}
    controller = PressureController(context=rclpy_context, namespace='/sync',
                                    parameter_overrides=[
                                        Parameter('control_rate', value=0.0),
                                        *(Parameter(k, value=v) for k, v in values.items())])
    listener.executor.add_node(controller)
    speeds = []
    sub = listener.node.create_subscription(Float64, '/sync/speed',
                                            lambda m: speeds.append(m.data), 10)
    pub = listener.node.create_publisher(Float64MultiArray, '/sync/delivery', 10)
    channels = ('t', 'angle', 'flow', 'torque', 'outlet_pressure')
    rng = np.random.default_rng(3)
    pressures = [rng.uniform(8e6, 1e7, N) for _ in range(6)]
    try:
        assert listener.spin_until(lambda: pub.get_subscription_count() and
                                   sub.get_publisher_count())
        for m, p_out in enumerate(pressures):
            rows = np.zeros((N, 5))
            rows[:, 0] = (m * N + np.arange(N)) / RATE
            rows[:, 4] = p_out
            pub.publish(Float64MultiArray(layout=layout(channels, N), data=rows.ravel()))
            assert listener.spin_until(lambda m=m: len(speeds) > m)
        law = PILaw(values['kp'], values['ki'], 0.0, 600.0, output=150.0)
        expected = [law.step(9e6 - p.mean(), N / RATE) for p in pressures]
        np.testing.assert_allclose(speeds, expected, rtol=1e-12)
    finally:
        listener.node.destroy_subscription(sub)
        listener.node.destroy_publisher(pub)
        listener.executor.remove_node(controller)
        controller.destroy_node()
