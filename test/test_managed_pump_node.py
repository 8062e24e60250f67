"""managed_pump_node over real DDS: nothing published until configure + activate, t from 0 on
activate, publishing stops on deactivate, and cleanup / configure again / shutdown work."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import Listener
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState

ROS_DOMAIN_ID = 69
RATE = 5000.0  # light on a loaded machine
N = 100


@pytest.fixture(scope='module')
def node(launch_node):
    return launch_node('igp_sim.nodes.managed_pump_node', '--ros-args',
                       '-p', f'sample_rate:={RATE}', '-p', f'publish_rate:={RATE / N}',
                       ready='unconfigured')


@pytest.fixture(scope='module')
def listener(rclpy_context, node):
    lis = Listener(rclpy_context, 'managed_listener', topics=('pressure', 'volume'),
                   diag_prefix='/pump_node')
    yield lis
    lis.close()


def call(listener, srv_type, name, request, timeout=30.0):
    return listener.call(srv_type, f'/pump_node/{name}', request, timeout)


def transition(listener, transition_id):
    req = ChangeState.Request(transition=Transition(id=transition_id))
    return call(listener, ChangeState, 'change_state', req).success


def state(listener):
    return call(listener, GetState, 'get_state', GetState.Request()).current_state.id


def received(listener):
    return sum(len(s) for s in listener.streams.values()) + len(listener.diagnostics)


def test_lifecycle(listener, node):
    assert state(listener) == State.PRIMARY_STATE_UNCONFIGURED
    listener.spin_for(1.0)
    assert received(listener) == 0  # unconfigured: nothing at all

    assert transition(listener, Transition.TRANSITION_CONFIGURE)
    assert state(listener) == State.PRIMARY_STATE_INACTIVE
    listener.spin_for(1.5)
    assert received(listener) == 0, 'published while inactive'

    assert transition(listener, Transition.TRANSITION_ACTIVATE)
    stream = listener.streams['pressure']
    assert listener.spin_until(lambda: len(stream) >= 20 and listener.diagnostics, 15), \
        node.output()
    rows = listener.rows('pressure')
    np.testing.assert_array_equal(rows[:, 0], np.arange(len(rows)) / RATE)  # t from 0
    assert len(listener.streams['volume']) >= 19

    assert transition(listener, Transition.TRANSITION_DEACTIVATE)
    listener.spin_for(0.3)  # what was in flight
    count = received(listener)
    listener.spin_for(1.5)
    assert received(listener) == count, 'published after deactivate'

    # cleanup releases everything; configure again + activate streams from t = 0 again
    assert transition(listener, Transition.TRANSITION_CLEANUP)
    assert state(listener) == State.PRIMARY_STATE_UNCONFIGURED
    assert transition(listener, Transition.TRANSITION_CONFIGURE)
    before = len(stream)
    assert transition(listener, Transition.TRANSITION_ACTIVATE)
    assert listener.spin_until(lambda: len(stream) >= before + 5, 15), node.output()
    assert stream[before][2][0, 0] == 0.0

    assert transition(listener, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert state(listener) == State.PRIMARY_STATE_FINALIZED
    listener.spin_for(0.3)
    count = received(listener)
    listener.spin_for(1.0)
    assert received(listener) == count
    assert node.stop() == 0
    assert 'Traceback' not in node.output()
