"""managed_pump_node against what any DDS client may send, over real DDS: transitions the
state does not have (raw ChangeState requests, not the CLI's checked ones), a configure that
fails on a bad start-up value and succeeds once the value is set right, hostile fault lists,
and memory that stays flat over repeated cleanup -> configure cycles."""

from __future__ import annotations

import time

import pytest
from conftest import Listener
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

ROS_DOMAIN_ID = 76
RATE = 20_000.0
N = 200
CYCLES = 10


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.managed_pump_node', '--ros-args',
                       '-p', f'sample_rate:={RATE}', '-p', f'publish_rate:={RATE / N}',
                       '-p', 'speed:=5000.0', ready='unconfigured')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'hostile_listener', topics=('pressure',),
                   diag_prefix=None)
    yield lis
    lis.close()


def change(listener, transition_id=0, label=''):
    req = ChangeState.Request(transition=Transition(id=transition_id, label=label))
    return listener.call(ChangeState, '/pump_node/change_state', req, 30.0).success


def state(listener):
    return listener.call(GetState, '/pump_node/get_state', GetState.Request()).current_state.id


def set_params(listener, **values):
    def value(v):
        if isinstance(v, str):
            return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
        if isinstance(v, bool):
            return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(v))

    req = SetParameters.Request(parameters=[Parameter(name=k, value=value(v))
                                            for k, v in values.items()])
    return listener.call(SetParameters, '/pump_node/set_parameters', req).results


def rss_mb(node):
    with open(f'/proc/{node.proc.pid}/status') as status:
        return next(int(line.split()[1]) for line in status if line.startswith('VmRSS')) / 1024


def test_a_failed_configure_is_fixed_by_setting_the_value(listener, node):
    assert not change(listener, Transition.TRANSITION_CONFIGURE)
    assert state(listener) == State.PRIMARY_STATE_UNCONFIGURED
    failed = next(line for line in node.output().splitlines() if 'configure failed' in line)
    assert "parameter 'speed'" in failed and '5000' in failed and '[-1100, 1100]' in failed
    # declared while unconfigured, and checked: out of range refused, in range taken
    assert not set_params(listener, speed=6000.0)[0].successful
    first, second = set_params(listener, sensor_range_min=5.0, sensor_range_max=1.0)
    assert first.successful  # (the service sets each in turn: 5 < the default maximum)
    assert not second.successful and 'minimum must be below the maximum' in second.reason
    assert set_params(listener, sensor_range_min=-1e12)[0].successful
    assert set_params(listener, speed=100.0)[0].successful
    assert change(listener, Transition.TRANSITION_CONFIGURE), node.output()
    assert state(listener) == State.PRIMARY_STATE_INACTIVE
    # fixed while configured: refused with the reason, not silently taken
    for name, value in (('sample_rate', 5000.0), ('publish_true_pressure', True)):
        fixed = set_params(listener, **{name: value})[0]  # the runtime's and the instrument's
        assert not fixed.successful and 'fixed while the pump is configured' in fixed.reason


def test_transitions_the_state_does_not_have_are_refused_and_the_node_lives(listener, node):
    assert state(listener) == State.PRIMARY_STATE_INACTIVE
    for transition_id in (Transition.TRANSITION_CONFIGURE, 99, 255):
        assert not change(listener, transition_id)
    assert not change(listener, label='no-such-transition')
    assert change(listener, Transition.TRANSITION_ACTIVATE)
    stream = listener.streams['pressure']
    assert listener.spin_until(lambda: len(stream) >= 3, 15), node.output()
    assert not change(listener, Transition.TRANSITION_CLEANUP)  # while active
    assert not change(listener, Transition.TRANSITION_ACTIVATE)
    before = len(stream)
    assert listener.spin_until(lambda: len(stream) >= before + 3, 10)  # still streaming
    assert node.proc.poll() is None
    assert 'is not available in state' in node.output()
    assert change(listener, Transition.TRANSITION_DEACTIVATE)
    assert change(listener, Transition.TRANSITION_CLEANUP)
    assert not change(listener, Transition.TRANSITION_ACTIVATE)  # unconfigured
    assert not change(listener, Transition.TRANSITION_DEACTIVATE)
    assert state(listener) == State.PRIMARY_STATE_UNCONFIGURED and node.proc.poll() is None


@pytest.mark.parametrize('text', [
    '[' * 10000 + ']' * 10000,
    '[{channel: p1, kind: offset, value: [&a [x,x,x,x,x,x,x,x,x,x], &b [*a,*a,*a,*a,*a,*a,*a,'
    '*a,*a,*a], &c [*b,*b,*b,*b,*b,*b,*b,*b,*b,*b], &d [*c,*c,*c,*c,*c,*c,*c,*c,*c,*c], &e [*d,'
    '*d,*d,*d,*d,*d,*d,*d,*d,*d], &f [*e,*e,*e,*e,*e,*e,*e,*e,*e,*e]]}]',
    '[' + ', '.join(['{channel: both, kind: spike, value: 1, rate: 1e6}'] * 60) + ']',
], ids=['deep', 'alias-bomb', 'too-costly'])
def test_hostile_fault_lists_are_refused_at_once(listener, node, text):
    started = time.monotonic()
    result = set_params(listener, faults=text)[0]
    assert time.monotonic() - started < 2.0
    assert not result.successful and result.reason.startswith('parameter faults')
    assert len(result.reason) < 400 and node.proc.poll() is None


def test_memory_stays_flat_over_cleanup_configure_cycles(listener, node):
    assert state(listener) == State.PRIMARY_STATE_UNCONFIGURED
    stream = listener.streams['pressure']
    sizes = []
    for _ in range(CYCLES):
        assert change(listener, Transition.TRANSITION_CONFIGURE), node.output()
        assert change(listener, Transition.TRANSITION_ACTIVATE)
        before = len(stream)
        assert listener.spin_until(lambda before=before: len(stream) > before, 10)
        assert change(listener, Transition.TRANSITION_DEACTIVATE)
        assert change(listener, Transition.TRANSITION_CLEANUP)
        sizes.append(rss_mb(node))
    # before the collector was given the released runtimes back: about 25 MB a cycle
    grown = sizes[-1] - sizes[2]
    assert grown < 2.5 * (CYCLES - 3), sizes


def test_every_bad_start_up_value_is_named_at_once(rclpy_context):
    """In-process: pump_node's parameters with three bad overrides of three kinds (out of
    range, across two values, a fault list) refuse the start with all three named."""
    import rclpy
    from rclpy.parameter import Parameter as Value

    from igp_sim.nodes.pump_node import build_runtime
    from igp_sim.parameters import ParameterError

    node = rclpy.create_node('bad_start', context=rclpy_context, parameter_overrides=[
        Value('speed', value=5000.0), Value('sensor_range_min', value=5.0),
        Value('sensor_range_max', value=1.0), Value('faults', value='[{kind: stuck}]')])
    try:
        with pytest.raises(ParameterError) as info:
            build_runtime(node)
        text = str(info.value)
        assert "'speed'" in text and '5000' in text
        assert 'the minimum must be below the maximum' in text
        assert "entry 0 (stuck): field 'channel' is missing" in text
        assert node.has_parameter('speed')  # declared all the same, settable
    finally:
        node.destroy_node()
