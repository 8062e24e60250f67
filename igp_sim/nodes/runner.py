"""The one ``main()`` of the igp_sim nodes: arguments, signals, errors, spinning.

``run_node`` prints usage and the node's parameter table for ``-h``/``--help`` (before
``--ros-args``) and exits 0 without starting ROS; turns ROS argument errors (a missing or
malformed ``--params-file``, a trailing ``-p``, an unknown ``--flag``, ``-p name:=``) and bad
parameters into one line on stderr and exit 2, never a traceback; and spins the node until
SIGINT/SIGTERM. The signals only set a flag that the spin loop checks, so that the node is never
torn down in the middle of a callback (rclpy's own handlers shut the context down at once).
"""

from __future__ import annotations

import re
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

#: ``spin(node, executor, stop) -> exit code``: the node's own loop (default: spin until stop).
SpinFunction = Callable[[Any, Any, threading.Event], int]


def user_arguments(argv: Sequence[str]) -> list[str]:
    """The arguments outside ``--ros-args ... [--]`` blocks (the program name left out)."""
    out, in_ros = [], False
    for arg in argv[1:]:
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--' and in_ros:
            in_ros = False
        elif not in_ros:
            out.append(arg)
    return out


def wants_help(argv: Sequence[str]) -> bool:
    """True if ``-h`` or ``--help`` is among the arguments outside ``--ros-args``."""
    return any(arg in ('-h', '--help') for arg in user_arguments(argv))


def usage_text(name: str, description: str, table: str) -> str:
    """The ``--help`` text of node ``name``."""
    return (f'usage: {name} [--ros-args [-p NAME:=VALUE ...] [--params-file FILE] '
            f'[-r __ns:=/NAMESPACE] ...]\n'
            f'       ros2 run igp_sim {name} --ros-args ...\n\n{description.strip()}\n\n'
            f'parameters:\n{table}')


def default_spin(node: Any, executor: Any, stop: threading.Event) -> int:
    """Spin ``executor`` until ``stop`` is set (by the signal handlers) or rclpy shuts down.

    The executor blocks in its wait set on a thread of its own, with no time-out: polling
    with a 0.1 s time-out woke it ten times a second, 0.6 % of a core on a 2-core machine,
    more than the rest of an idle node. The main thread waits for ``stop`` (a signal's handler
    runs there) and then wakes the executor through a guard condition. An exception of a
    callback ends the spin and is raised here.
    """
    import rclpy

    wake = node.create_guard_condition(lambda: None)
    failure: list[BaseException] = []

    def spin() -> None:
        try:
            while not stop.is_set() and rclpy.ok():
                executor.spin_once()
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            failure.append(exc)
        finally:
            stop.set()

    thread = threading.Thread(target=spin, name='executor', daemon=True)
    thread.start()
    stop.wait()
    wake.trigger()
    thread.join(10.0)
    node.destroy_guard_condition(wake)
    if failure:
        raise failure[0]
    return 0


def _ros_error_text(exc: BaseException) -> str:
    """Rcl's error text without its source locations; unknown arguments listed plainly."""
    text = ' '.join(str(exc).split()) or type(exc).__name__
    text = re.sub(r', at \S+:\d+', '', text).replace('failed to initialize rcl: ', '')
    if 'UnknownROSArgs' in type(exc).__name__:
        text = f'unknown ROS arguments {text.strip("[]")}'
    return text


def run_node(name: str, factory: Callable[[], Any], args: Sequence[str] | None = None, *,
             help_text: Callable[[], str] | str = '', spin: SpinFunction = default_spin,
             errors: tuple[type[BaseException], ...] = (ValueError, OSError)) -> int:
    """Run the node made by ``factory()`` until SIGINT/SIGTERM; the exit code.

    ``args`` is the whole command line (default ``sys.argv``). Exit 0 after a signal (or what
    ``spin`` returns), 2 for bad ROS arguments or a construction error of a type in ``errors``
    (``ParameterError`` is a ``ValueError``).
    """
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        print(help_text() if callable(help_text) else help_text)
        return 0
    unknown = user_arguments(argv)
    if unknown:
        print(f'{name}: error: unknown arguments {" ".join(unknown)}: ROS arguments go after '
              f'--ros-args (see {name} --help)', file=sys.stderr)
        return 2
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # noqa: BLE001 - rcl's argument errors have no common base
        print(f'{name}: error: invalid ROS arguments: {_ros_error_text(exc)}\n'
              f'{name}: usage: {name} --ros-args -p NAME:=VALUE --params-file FILE ... '
              f'(see {name} --help)', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    node = None
    try:
        try:
            node = factory()
        except errors as exc:
            print(f'{name}: error: {exc}', file=sys.stderr)
            return 2
        except Exception as exc:  # noqa: BLE001 - e.g. rcl's parameter-override errors
            if type(exc).__module__.startswith('rclpy') or 'RCLError' in type(exc).__name__:
                print(f'{name}: error: {_ros_error_text(exc)}', file=sys.stderr)
                return 2
            raise
        executor.add_node(node)
        return spin(node, executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
