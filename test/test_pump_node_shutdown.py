"""The nodes' start and end: pump_node exits 0 on SIGINT and SIGTERM and reads --params-file;
bad parameters and bad ROS arguments are refused with one line naming what was wrong and exit
code 2, never a traceback; --help prints usage and the parameter table without starting ROS.

The refusals are checked by calling each node's ``main`` in this process (the same code a
process runs); a few cases run as real processes for the exit code itself."""

from __future__ import annotations

import signal
import subprocess
import sys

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


NODES = ('igp_sim.nodes.pump_node', 'igp_sim.nodes.recorder_node', 'igp_sim.nodes.replay_node')


def run_module(module, *args, env):
    """``python -m module args``: the finished process (output captured)."""
    return subprocess.run([sys.executable, '-m', module, *args], env=env, capture_output=True,
                          text=True, timeout=60, stdin=subprocess.DEVNULL)


@pytest.fixture
def run_main(ros_env, capfd, monkeypatch):
    """``run_main(module, *args)``: the node's ``main`` run in this process with the command
    line ``[name, *args]``; (exit code, stdout, stderr). What a refusal is made of (argument
    checks, rclpy.init, parameter declaration) runs here as in a process of its own; the
    signal handlers ``main`` installs are put back afterwards, and Fast DDS is left at its
    defaults (the writer profile is the signal tests' business, not a refusal's)."""
    import importlib

    monkeypatch.setenv('IGP_SIM_FASTDDS_PROFILE', '0')
    names = ['SIGINT', 'SIGTERM', 'SIGXFSZ']
    saved = {n: signal.getsignal(getattr(signal, n)) for n in names if hasattr(signal, n)}

    def run(module, *args):
        capfd.readouterr()
        try:
            code = importlib.import_module(module).main([module.rsplit('.', 1)[1], *args])
        finally:
            for name, handler in saved.items():
                signal.signal(getattr(signal, name), handler)
        out, err = capfd.readouterr()
        return code, out, err

    return run


BAD_PARAMETERS = [
    (['-p', 'speed:=5000.0'], "'speed'"),
    (['-p', 'speed:=fast'], "'speed' must be a number"),
    (['-p', 'speed:=-5.0'], 'allow_reverse'),
    (['-p', 'face_width:=0.0'], '(0, 1]'),
    (['-p', 'teeth_ring:=14'], 'teeth_ring >= teeth_pinion + 2'),
]


@pytest.mark.parametrize('args, message', BAD_PARAMETERS)
def test_bad_parameters_are_refused_with_exit_2_and_a_reason(run_main, args, message):
    code, out, err = run_main(MODULE, '--ros-args', *args)
    assert code == 2, out + err
    assert message in err and 'pump_node: error:' in err
    assert 'Traceback' not in out + err and 'ready:' not in out + err


def test_a_bad_parameter_exits_the_process_with_2(launch_node):
    """The exit code of the process itself (``python -m``, as ros2 run starts it)."""
    args, message = BAD_PARAMETERS[0]
    node = launch_node(MODULE, '--ros-args', *args, ready=None)
    assert node.proc.wait(30) == 2, node.output()
    assert message in node.output() and 'Traceback' not in node.output()


@pytest.mark.parametrize('module', NODES)
def test_help_prints_usage_and_parameters_without_starting(run_main, module):
    code, out, err = run_main(module, '--help')
    name = module.rsplit('.', 1)[1]
    assert code == 0, err
    assert out.startswith(f'usage: {name} [--ros-args') and 'parameters:' in out
    assert 'ready:' not in out + err and 'Traceback' not in err
    if name == 'pump_node':  # the one table: every row, with its range
        from igp_sim.nodes.pump_runtime import ALL_PARAMETERS
        for row in ALL_PARAMETERS:
            assert f'  {row.name} ' in out
        assert 'speed' in out and '[-1100, 1100]' in out


def test_help_exits_the_process_with_0_before_ros_starts(ros_env):
    out = run_module(MODULE, '--help', env=ros_env)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith('usage: pump_node [--ros-args') and not out.stderr


BAD_ARGUMENTS = [
    (NODES[0], ['--ros-args', '--params-file', '/nonexistent/pump.yaml'],
     "Couldn't parse params file"),
    (NODES[0], ['--ros-args', '--params-file', 'MALFORMED'], "Couldn't parse params file"),
    (NODES[0], ['--ros-args', '-p'], 'trailing -p'),
    (NODES[0], ['--ros-args', '--flag'], "unknown ROS arguments '--flag'"),
    (NODES[0], ['--bogus'], 'unknown arguments --bogus'),
    (NODES[1], ['--ros-args', '-p', 'output:='], "'-p output:='"),
    (NODES[2], ['--ros-args', '--flag'], "unknown ROS arguments '--flag'"),
]


@pytest.mark.parametrize('module, args, message', BAD_ARGUMENTS)
def test_bad_ros_arguments_are_refused_with_exit_2_without_a_traceback(run_main, tmp_path,
                                                                       module, args, message):
    if 'MALFORMED' in args:
        bad = tmp_path / 'bad.yaml'
        bad.write_text('/**:\n  ros__parameters:\n    speed: [1, 2\n')
        args = [str(bad) if a == 'MALFORMED' else a for a in args]
    code, out, err = run_main(module, *args)
    name = module.rsplit('.', 1)[1]
    assert code == 2, err
    assert message in err and f'{name}: error:' in err
    assert 'Traceback' not in err + out and 'ready:' not in err


def test_bad_ros_arguments_exit_the_process_with_2(ros_env):
    module, args, message = BAD_ARGUMENTS[0]
    out = run_module(module, *args, env=ros_env)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and 'Traceback' not in out.stderr + out.stdout
