"""pump_node as a process: clean exit 0 on SIGINT and SIGTERM, --params-file, and clear
start-up errors (exit 2) for bad parameters."""

from __future__ import annotations

import signal

import pytest

ROS_DOMAIN_ID = 63
MODULE = 'igp_sim.nodes.pump_node'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_signal_exits_cleanly(launch_node, sig):
    node = launch_node(MODULE, '--ros-args', '-p', 'sample_rate:=5000.0')
    assert node.proc.poll() is None
    assert node.stop(sig) == 0, node.output()
    assert 'Traceback' not in node.output()


def test_params_file(launch_node, tmp_path):
    path = tmp_path / 'pump.yaml'
    path.write_text('/**:\n  ros__parameters:\n    speed: 100.0\n    sample_rate: 10000.0\n'
                    '    publish_rate: 50.0\n')
    node = launch_node(MODULE, '--ros-args', '--params-file', str(path))
    assert 'ready: 10000 samples/s, 200 samples per message' in node.output()
    assert 'speed 100 rad/s' in node.output()
    node.wait_for('stream started at clock t=')  # the clock time of t = 0, logged
    assert node.stop(signal.SIGTERM) == 0


@pytest.mark.parametrize('args, message', [
    (['-p', 'speed:=5000.0'], "'speed'"),
    (['-p', 'speed:=fast'], "'speed' must be a number"),
    (['-p', 'speed:=-5.0'], 'allow_reverse'),
    (['-p', 'face_width:=0.0'], '(0, 1]'),
    (['-p', 'teeth_ring:=14'], 'teeth_ring >= teeth_pinion + 2'),
])
def test_bad_parameters_exit_2_with_a_reason(launch_node, args, message):
    node = launch_node(MODULE, '--ros-args', *args, ready=None)
    assert node.proc.wait(30) == 2, node.output()
    assert message in node.output() and 'Traceback' not in node.output()
