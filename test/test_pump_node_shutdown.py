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


NODES = ('igp_sim.nodes.pump_node', 'igp_sim.nodes.recorder_node', 'igp_sim.nodes.replay_node')


def run_module(module, *args, env):
    import subprocess
    import sys

    return subprocess.run([sys.executable, '-m', module, *args], env=env, capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize('module', NODES)
def test_help_prints_usage_and_parameters_without_starting(ros_env, module):
    out = run_module(module, '--help', env=ros_env)
    name = module.rsplit('.', 1)[1]
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f'usage: {name} [--ros-args') and 'parameters:' in out.stdout
    assert 'ready:' not in out.stdout + out.stderr and 'Traceback' not in out.stderr
    if name == 'pump_node':  # the one table: every row, with its range
        from igp_sim.nodes.pump_runtime import ALL_PARAMETERS
        for row in ALL_PARAMETERS:
            assert f'  {row.name} ' in out.stdout
        assert 'speed' in out.stdout and '[-1100, 1100]' in out.stdout


@pytest.mark.parametrize('module, args, message', [
    (NODES[0], ['--ros-args', '--params-file', '/nonexistent/pump.yaml'],
     "Couldn't parse params file"),
    (NODES[0], ['--ros-args', '--params-file', 'MALFORMED'], "Couldn't parse params file"),
    (NODES[0], ['--ros-args', '-p'], 'trailing -p'),
    (NODES[0], ['--ros-args', '--flag'], "unknown ROS arguments '--flag'"),
    (NODES[0], ['--bogus'], 'unknown arguments --bogus'),
    (NODES[1], ['--ros-args', '-p', 'output:='], "'-p output:='"),
    (NODES[2], ['--ros-args', '--flag'], "unknown ROS arguments '--flag'"),
])
def test_bad_ros_arguments_exit_2_without_a_traceback(ros_env, tmp_path, module, args, message):
    if 'MALFORMED' in args:
        bad = tmp_path / 'bad.yaml'
        bad.write_text('/**:\n  ros__parameters:\n    speed: [1, 2\n')
        args = [str(bad) if a == 'MALFORMED' else a for a in args]
    out = run_module(module, *args, env=ros_env)
    name = module.rsplit('.', 1)[1]
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and f'{name}: error:' in out.stderr
    assert 'Traceback' not in out.stderr + out.stdout and 'ready:' not in out.stderr
