"""Shared fixtures: models built once per session, the one pure-Python twin run, and ROS (DDS
kept on loopback, one ROS domain per test module, node processes).

``model`` is the default ``PressureModel`` (``ModelParameters()``) and ``build_model(params,
variant, groove_points)`` any other, each built once per session (a model is immutable: a
frozen dataclass whose arrays no code writes to); a module that needs another model as its
``model`` defines a fixture of that name. ``pure_python`` runs every scenario of twins.py once
without numba, in one process, and gives their results by name.

A test module that talks DDS sets ``ROS_DOMAIN_ID = <id>`` at module level (ids 60-79 belong to
the pump_node tests; each module its own) and uses ``ros_env`` / ``rclpy_context`` /
``launch_node``. ``IGP_SIM_TEST_DOMAIN_OFFSET`` (default 0) is added to every module's id, so
that two checkouts can run the suite at once on one machine without cross-talk (ids 50-79 plus
the offset must stay within 0-232).
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parent.parent
TEST = Path(__file__).resolve().parent


@pytest.fixture(scope='session')
def build_model() -> Callable[..., Any]:
    """``build_model(params=None, variant='consistent', groove_points=401)``: the
    ``PressureModel`` of ``params`` (default ``ModelParameters()``), built once per session."""
    from igp_sim.core.pressure import PressureModel
    from igp_sim.parameters import ModelParameters

    built: dict[tuple, PressureModel] = {}

    def build(params: ModelParameters | None = None, variant: str = 'consistent',
              groove_points: int = 401) -> PressureModel:
        key = (params or ModelParameters(), variant, groove_points)
        if key not in built:
            built[key] = PressureModel.build(*key)
        return built[key]

    return build


@pytest.fixture(scope='session')
def model(build_model: Callable[..., Any]) -> Any:
    """The default model, ``PressureModel.build(ModelParameters())``, shared by the session."""
    return build_model()


@pytest.fixture(scope='session')
def pure_python() -> dict[str, Any]:
    """The result of every scenario of twins.py, by name, run once in one process with
    ``IGP_SIM_NO_JIT=1`` (igp_sim's plain-Python twins of its compiled kernels)."""
    with tempfile.TemporaryDirectory(prefix='twins-') as tmp:
        out = Path(tmp) / 'twins.pickle'
        env = dict(os.environ, IGP_SIM_NO_JIT='1', PYTHONPATH=os.pathsep.join(
            p for p in (str(REPO), str(TEST), os.environ.get('PYTHONPATH', '')) if p))
        done = subprocess.run([sys.executable, str(TEST / 'twins.py'), str(out)], env=env,
                              capture_output=True, text=True, timeout=600,
                              stdin=subprocess.DEVNULL)
        if done.returncode != 0:
            pytest.fail(f'the pure-Python twin run failed ({done.returncode}):\n{done.stderr}')
        return pickle.loads(out.read_bytes())


@pytest.fixture(scope='module')
def ros_env(request: pytest.FixtureRequest) -> Iterator[dict[str, str]]:
    """Set ROS_DOMAIN_ID (from the module's ``ROS_DOMAIN_ID``) and loopback-only discovery in
    this process for the module; yield the environment for child processes."""
    domain = getattr(request.module, 'ROS_DOMAIN_ID', None)
    if domain is None:
        pytest.fail(f'{request.module.__name__} must set ROS_DOMAIN_ID = <id> at module level')
    saved = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                            'PYTHONPATH')}
    domain += int(os.environ.get('IGP_SIM_TEST_DOMAIN_OFFSET', '0'))
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    path = os.environ.get('PYTHONPATH', '')
    os.environ['PYTHONPATH'] = os.pathsep.join(p for p in (str(REPO), path) if p)
    yield dict(os.environ)
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


#: The Fast DDS profile of this process's writers (heartbeat every 50 ms, not 3 s)
WRITER_PROFILE = TEST / 'fastdds_test_writers.xml'
_PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


def _load_test_writer_profile(context: object) -> None:
    """Have Fast DDS load WRITER_PROFILE for this process: it reads its profiles file once,
    when the process's first participant is made (the first node of the first context), so
    the variable is set only around making one, and never seen by the node processes a test
    starts. Nothing is changed if Fast DDS is configured otherwise (a variable already set)."""
    import rclpy

    if any(os.environ.get(name) for name in _PROFILE_VARIABLES):
        return
    os.environ[_PROFILE_VARIABLES[0]] = str(WRITER_PROFILE)
    try:
        rclpy.create_node('profile_loader', context=context).destroy_node()
    finally:
        del os.environ[_PROFILE_VARIABLES[0]]


@pytest.fixture(scope='module')
def rclpy_context(ros_env: dict[str, str]) -> Iterator[object]:
    """An initialized rclpy Context of its own (no signal handlers), shut down after."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env['ROS_DOMAIN_ID']),
               signal_handler_options=SignalHandlerOptions.NO)
    _load_test_writer_profile(context)
    yield context
    context.try_shutdown()


class NodeProcess:
    """A node run as ``python -m MODULE ARGS`` in its own session, output in a file."""

    def __init__(self, module: str, args: list[str], env: dict[str, str]) -> None:
        self._log = tempfile.NamedTemporaryFile(  # noqa: SIM115 - lives as long as the node
            prefix='node-', suffix='.log', delete=False)
        self.proc = subprocess.Popen([sys.executable, '-m', module, *args], env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)

    def output(self) -> str:
        """Everything the process printed so far."""
        return Path(self._log.name).read_text(errors='replace')

    def wait_for(self, text: str, timeout: float = 30.0) -> None:
        """Wait until ``text`` appears in the output; fail if the process exits first."""
        deadline = time.monotonic() + timeout
        while text not in self.output():
            if self.proc.poll() is not None:
                pytest.fail(f'node exited with {self.proc.returncode} before {text!r}:\n'
                            f'{self.output()}')
            if time.monotonic() > deadline:
                pytest.fail(f'no {text!r} from the node within {timeout} s:\n{self.output()}')
            time.sleep(0.05)

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` to the process group and return the exit code (kill after timeout)."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, sig)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        return self.proc.returncode

    def close(self) -> None:
        self.stop(signal.SIGKILL if self.proc.poll() is None else signal.SIGINT)
        self._log.close()
        os.unlink(self._log.name)


@pytest.fixture(scope='module')
def launch_node(ros_env: dict[str, str]) -> Iterator[object]:
    """``launch_node(module, *args, ready='ready:')`` starts a node process and waits for its
    readiness line; every node started is stopped at the end of the module."""
    started: list[NodeProcess] = []

    def launch(module: str, *args: str, ready: str | None = 'ready:',
               env: dict[str, str] | None = None) -> NodeProcess:
        node = NodeProcess(module, list(args), env or ros_env)
        started.append(node)
        if ready:
            node.wait_for(ready)
        return node

    yield launch
    for node in started:
        node.close()


class Listener:
    """An in-test rclpy node that records ``Float64MultiArray`` streams and diagnostics.

    ``streams[topic]`` is a list of ``(receive_time, labels, rows)``: ``labels`` the layout
    labels and ``rows`` an N x K numpy array. ``diagnostics`` holds ``DiagnosticStatus``es
    whose name starts with ``diag_prefix``.
    """

    def __init__(self, context: object, name: str, topics: tuple[str, ...] = ('pressure',),
                 diag_prefix: str | None = 'pump_node') -> None:
        import numpy as np
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray

        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.streams: dict[str, list] = {topic: [] for topic in topics}
        self.diagnostics: list = []
        self.msgs: dict[str, list] = {topic: [] for topic in topics}  # raw messages
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

        def on_array(topic: str, msg: Float64MultiArray) -> None:
            dims = msg.layout.dim
            rows = np.frombuffer(msg.data, dtype=np.float64).reshape(dims[0].size, dims[1].size)
            self.streams[topic].append((time.monotonic(), [d.label for d in dims], rows.copy()))
            self.msgs[topic].append(msg)

        self.subs = [self.node.create_subscription(
            Float64MultiArray, topic, lambda m, topic=topic: on_array(topic, m), qos)
            for topic in topics]
        if diag_prefix is not None:
            def on_diag(msg: DiagnosticArray) -> None:
                self.diagnostics.extend(s for s in msg.status if s.name.startswith(diag_prefix))
            self.subs.append(self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                                           on_diag, 10))

    def call(self, srv_type: Any, service: str, request: Any, timeout: float = 10.0) -> Any:
        """Call ``service`` (its full name) and return the response; fail on a time-out."""
        client = self.node.create_client(srv_type, service)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f'no {service} in {timeout} s'
            future = client.call_async(request)
            assert self.spin_until(future.done, timeout), f'{service}: no answer in {timeout} s'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def rows(self, topic: str = 'pressure'):
        """All samples received on ``topic`` so far, concatenated (M x K)."""
        import numpy as np
        return np.concatenate([rows for _, _, rows in self.streams[topic]])

    def spin_until(self, predicate, timeout: float = 10.0) -> bool:
        """Spin until ``predicate()`` is true; False on timeout."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def last_diagnostic(self) -> dict[str, str]:
        """Key/values of the newest status, plus ``level`` and ``message``."""
        status = self.diagnostics[-1]
        values = {kv.key: kv.value for kv in status.values}
        values['level'] = int.from_bytes(status.level, 'little') if isinstance(
            status.level, bytes) else int(status.level)
        values['message'] = status.message
        return values

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def tick(publisher: Any, ns: int) -> None:
    """Publish ``rosgraph_msgs/Clock`` = ``ns`` on ``publisher``."""
    from rosgraph_msgs.msg import Clock

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(ns, 10**9)
    publisher.publish(msg)


def hold_clock(listener: Listener, publisher: Any, node: NodeProcess, ns: int,
               timeout: float = 20.0) -> None:
    """Publish /clock = ``ns`` until ``node`` logs that a stream started (again).

    A pump_node with ``use_sim_time`` starts its stream at the first clock time it reads, and
    it logs "ready:" before it spins: a time held for a guessed while (0.25 s) was, on a loaded
    machine, not yet seen when the next tick came, and the stream started there instead.
    """
    before = node.output().count('stream started')

    def started() -> bool:
        tick(publisher, ns)
        return node.output().count('stream started') > before

    assert listener.spin_until(started, timeout), node.output()
