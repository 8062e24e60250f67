"""The runtime of pump_node, composable into any rclpy node (plain or managed).

``PumpRuntime(node)`` declares the parameters of the one table on ``node``, builds and compiles
the model (``_warm_up``), and wires the topics, parameter callbacks and the 1 Hz diagnostics
timer. ``start()`` starts a production thread that sleeps until the next message is due on the
node clock, produces its N samples in one compiled call per input change, passes the pressure
rows through ``processor`` and publishes from preallocated buffers; the executor is left to
subscriptions, parameters, services and diagnostics. ``stop()`` joins the thread; ``restart()``
restarts the stream at t = 0 at the next clock reading.

Timing guarantees (see docs/pump_node.md): sample k of a stream has ``t = k / sample_rate``
exactly and lies at clock time ``stream_start + t``; every message holds N samples and is
published once the clock has passed its last sample; an input received at clock time T applies
from the first sample after T. With ``use_sim_time`` the samples depend only on the ``/clock``
readings at which inputs arrive (lockstep runs are bit-identical). A clock that jumps back, or
switches between system and sim time, restarts the stream; one that leaps ahead by more than
``MAX_BACKLOG_S`` skips ahead on the same grid (a gap in t, counted as ``samples_skipped``).
"""

from __future__ import annotations

import array
import ctypes
import gc
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from igp_sim import ros_params
from igp_sim.core import jit
from igp_sim.core.hold import hold_nonfinite
from igp_sim.core.pressure import PressureModel
from igp_sim.core.startup import warm_up
from igp_sim.core.stream import PRESSURE_CHANNELS, VOLUME_CHANNELS, PressureStream
from igp_sim.core.summary import interference_log_level, interference_note
from igp_sim.nodes import publishing_loop as loop
from igp_sim.nodes.input_qos import INPUT_QOS
from igp_sim.nodes.schedule import InputSchedule, StreamClock
from igp_sim.parameters import (
    MODEL_PARAMETERS,
    NODE_PARAMETERS,
    ModelParameters,
    ParameterError,
    spec,
    validate_value,
)

#: Every parameter of the node, in table order.
ALL_PARAMETERS = MODEL_PARAMETERS + NODE_PARAMETERS

#: Parameters fixed at start (``live=False`` in the table): the gear and side-plate geometry
#: cannot change on a running pump, and sample_rate/publish_rate define the sample grid and the
#: message size that consumers rely on.
READ_ONLY = frozenset(row.name for row in ALL_PARAMETERS if not row.live)

#: Inputs that arrive as messages as well as parameters; they take effect at the next sample.
INPUTS = ('speed', 'inlet_pressure', 'outlet_pressure')

_MODEL_NAMES = frozenset(p.name for p in MODEL_PARAMETERS)
_ALL_NAMES = frozenset(p.name for p in ALL_PARAMETERS)

#: Lag behind the clock (s) above which diagnostics say WARN / ERROR.
LAG_WARN_S = 0.1
LAG_ERROR_S = 1.0
#: Most simulated time the node catches up after falling behind, s; a clock that leaps further
#: ahead is skipped (the stream resumes at the new time, on the same grid).
MAX_BACKLOG_S = 1.0
#: Longest sleep of the production thread, s (it is woken on every /clock change anyway).
MAX_SLEEP_S = 0.1
#: Longest run of the compiled publishing loop before Python's bookkeeping, s.
LOOP_S = 0.1
#: History of the pressure and volume publishers: this long in messages, s, at least
#: HISTORY_MIN messages.
HISTORY_S = 2.0
HISTORY_MIN = 100
#: Minimum interval between two warnings about the same rejected input, s (steady time).
WARN_THROTTLE_S = 1.0


def layout(channels: tuple[str, ...], n: int) -> MultiArrayLayout:
    """Layout of a message of ``n`` samples x ``len(channels)`` channels, row-major."""
    k = len(channels)
    return MultiArrayLayout(dim=[
        MultiArrayDimension(label='sample', size=n, stride=n * k),
        MultiArrayDimension(label=','.join(channels), size=k, stride=k)], data_offset=0)


class ArrayPublisher:
    """A ``Float64MultiArray`` publisher of N x K rows from one preallocated serialized message.

    The message (layout and N x K doubles) is serialized once; ``rows`` is a writable N x K
    numpy view of its data section, so publishing is a copy of the bytes into the middleware,
    with no Python message object and no conversion. Fill ``rows`` and ``publish()``, or
    ``publish(other_rows)`` to copy other rows in first.
    """

    def __init__(self, node: Node, topic: str, channels: tuple[str, ...], n: int,
                 qos: QoSProfile) -> None:
        from rclpy.serialization import deserialize_message, serialize_message

        self.publisher = node.create_publisher(Float64MultiArray, topic, qos)
        size = n * len(channels)
        template = Float64MultiArray(layout=layout(channels, n),
                                     data=array.array('d', bytes(8 * size)))
        self._buffer = bytearray(serialize_message(template))
        offset = len(self._buffer) - 8 * size  # data is the last field, 8-byte aligned
        self.rows = np.frombuffer(self._buffer, dtype='<f8', count=size,
                                  offset=offset).reshape(n, len(channels))
        self.rows[...] = np.arange(size).reshape(n, len(channels))
        check = deserialize_message(bytes(self._buffer), Float64MultiArray)
        if list(check.data) != list(range(size)) or check.layout != template.layout:
            raise RuntimeError('unexpected serialized layout of Float64MultiArray')
        #: the message as an ``rcl_serialized_message_t`` (for ``rcl_publish_serialized_message``)
        self.serialized = loop.serialized_message(self._buffer)

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def publish(self, rows: np.ndarray | None = None) -> None:
        if rows is not None and rows is not self.rows:
            self.rows[...] = rows
        self.publisher.publish(bytes(self._buffer))


class MessageProcessor(Protocol):
    """A processing step between the simulated pressures and the ``pressure`` topic.

    ``process(rows, first_index, volume)`` gets the N x 4 rows of one message (t, angle, p1,
    p2) and its N x 5 ``volume`` rows (both views into reused buffers: copy what you keep) and
    the stream index of its first sample, and returns the ``(pressure, volume)`` row pairs to
    publish now: ``[(rows, volume)]`` (possibly changed in place), ``[]`` to drop the message,
    or several to release held ones. ``restart(first_index)`` is called whenever the stream
    starts, restarts or skips ahead. Both run on the production thread. An optional
    ``diagnostics() -> (level, problems, values)`` adds to the node's diagnostic status, an
    optional ``passes_through(first_index, n) -> bool`` (production thread) says that the
    message of samples ``first_index ..`` would be published unchanged and at once: then the
    samples are written straight into the message buffers and ``process`` is not called. An
    optional ``loop_sensor(first_index, n)`` returns, when the samples ``first_index ..
    first_index + n - 1`` would only pass through a transducer and be published at once, that
    transducer's ``(coefficients, state, key)`` (``Transducer``'s arrays): the compiled loop
    then applies it itself, on that state; else None.
    """

    def process(self, rows: np.ndarray, first_index: int, volume: np.ndarray
                ) -> Sequence[tuple[np.ndarray, np.ndarray]]: ...

    def restart(self, first_index: int) -> None: ...


class PassThrough:
    """The default processing step: publish the simulated pressures as they are."""

    def passes_through(self, first_index: int, n: int) -> bool:
        return True

    def process(self, rows: np.ndarray, first_index: int, volume: np.ndarray
                ) -> Sequence[tuple[np.ndarray, np.ndarray]]:
        return ((rows, volume),)

    def restart(self, first_index: int) -> None:
        pass


class PumpRuntime:
    """Clock, sample grid, inputs, production thread, publishing and diagnostics of a pump."""

    def __init__(self, node: Node, processor: MessageProcessor | None = None) -> None:
        self.node = node
        self.processor: MessageProcessor = processor or PassThrough()
        self._log = node.get_logger()
        values = ros_params.declare_parameters(node, ALL_PARAMETERS, READ_ONLY)
        self._params = ModelParameters.from_mapping(
            {k: v for k, v in values.items() if k in _MODEL_NAMES})
        self._allow_reverse: bool = values['allow_reverse']
        self._hardware_id: str = values.get('hardware_id', 'igp_sim')
        if self._params.speed < 0 and not self._allow_reverse:
            raise ParameterError(
                f'parameter speed={self._params.speed!r} rad/s is negative (reverse rotation); '
                'set allow_reverse:=true to allow it')
        self.sample_rate: float = values['sample_rate']
        self.n = max(1, round(self.sample_rate / values['publish_rate']))
        self.message_period = self.n / self.sample_rate
        if abs(self.message_period * values['publish_rate'] - 1.0) > 1e-9:
            self._log.warning(
                f'sample_rate/publish_rate = {self.sample_rate / values["publish_rate"]:g} '
                f'is not an integer: publishing {self.n} samples per message, '
                f'{1.0 / self.message_period:g} messages/s')

        self._schedule = InputSchedule({name: float(getattr(self._params, name))
                                        for name in INPUTS})
        self._clock = StreamClock(self.sample_rate, self.n,
                                  tolerance_ns=int(self.message_period * 1e9),
                                  max_backlog_s=MAX_BACKLOG_S)
        self._stream: PressureStream | None = None
        self._offset = 0  # stream index of the stream's sample 0 (after a skip ahead)
        self._next = 0  # stream index of the next sample to produce
        self._resume: int | None = None  # where a message the solver failed in goes on
        self._resume_direct = False  # ... and whether it was being written into the messages
        self._last_good = np.full(2, math.nan)  # last finite p1, p2 (for the hold)
        self._last_t = math.nan  # t of the last published sample, s since the stream start
        self._waiting = False

        # counters for diagnostics
        self.messages = 0
        self.loop_messages = 0  # of them, published by the compiled loop
        self.samples = 0  # produced since the node started, over every (re)start
        self._rejected = dict.fromkeys(INPUTS, 0)
        self._rejected_window = 0
        self._replaced = 0
        self._replaced_window = 0
        self._skipped_window = 0
        self._solver_error = ''
        self._solver_errors_window = 0
        self._compute_s = 0.0
        self._warned: dict[str, tuple[float, int]] = {}  # name -> (last warning, suppressed)
        self._window = (time.monotonic(), time.process_time(), 0, 0.0, None)

        self._model = self._warm_up()
        note = interference_note(self._model)
        if note:  # the pair interferes: say how much of the cells it seals off
            getattr(node.get_logger(), interference_log_level(self._model))(note)
        # HISTORY_S of messages (at least 100): after a stall of the node, its catch-up burst
        # (at most MAX_BACKLOG_S of messages) is not overwritten before a reliable subscriber,
        # itself stalled for up to a second, has taken it
        qos = QoSProfile(
            depth=max(HISTORY_MIN, math.ceil(HISTORY_S / self.message_period)),
            reliability=ReliabilityPolicy.RELIABLE)
        self.pressure = ArrayPublisher(node, 'pressure', PRESSURE_CHANNELS, self.n, qos)
        self.volume = ArrayPublisher(node, 'volume', VOLUME_CHANNELS, self.n, qos)
        self._pressure_rows = np.zeros_like(self.pressure.rows)
        self._volume_rows = np.zeros_like(self.volume.rows)
        # compile the writing of samples into these very arrays now, not at t = 0 (the
        # message buffers and the processor's input buffers; their numba types are those of
        # production), on a throw-away stream
        scratch = PressureStream(self._model, self.sample_rate)
        for p_rows, v_rows in ((self.pressure.rows, self.volume.rows),
                               (self._pressure_rows, self._volume_rows)):
            scratch.advance_rows(1, *(self._schedule.inputs[name] for name in INPUTS),
                                 p_rows, v_rows)
            hold_nonfinite(p_rows, v_rows, np.full(2, math.nan), 0.0)
        self._loop = self._make_loop(values['compiled_loop'], scratch)
        self._loop_args: tuple = ()
        self._loop_sensor: tuple = loop.NO_SENSOR
        self._reading = 0  # the production thread's last clock reading, ns
        self._in_loop = False
        self._count_lock = threading.Lock()  # the counters while the loop runs
        self._fence_lock = threading.Lock()  # (see _call_loop)
        self._pub_diag = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._subs = {
            name: node.create_subscription(
                Float64, name, lambda msg, name=name: self._on_input(name, msg.data), INPUT_QOS)
            for name in INPUTS}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = node.create_timer(1.0, self.publish_diagnostics, clock=steady,
                                             autostart=False)  # runs while started
        node.add_on_set_parameters_callback(self._on_set_parameters)

        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        # woken on every /clock change and on a switch between system and sim time
        self._jump_handle = node.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=lambda _jump: self._attend())
        self._log.info(
            f'ready: {self.sample_rate:g} samples/s, {self.n} samples per message on '
            f'{self.pressure.topic_name} and {self.volume.topic_name}; '
            f'speed {self._schedule.inputs["speed"]:g} rad/s')

    # --- life cycle ----------------------------------------------------------------------

    def start(self) -> None:
        """Start producing (a new stream at the next clock reading).

        First moves every object of the process so far out of the cyclic garbage collector's
        sight (``gc.freeze``, process-wide): numba, scipy and the model are some 150 000
        objects that live as long as the process, and a full collection over them held the
        GIL for 20-120 ms, stalling the production thread (messages up to 0.3 s late on a
        loaded machine); after it, a full collection takes about a millisecond.
        """
        if self._thread is not None:
            return
        gc.collect()
        gc.freeze()
        self._clock.grid = None
        self._stream = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name='pump_stream', daemon=True)
        self._thread.start()
        self._diag_timer.reset()

    def stop(self, timeout: float = 5.0) -> None:
        """Stop producing; the message in production is finished and published first."""
        thread, self._thread = self._thread, None
        if thread is None:
            return
        self._diag_timer.cancel()
        self._stop.set()
        self._attend()
        thread.join(timeout)

    def restart(self, reason: str = 'restart requested') -> None:
        """Restart the stream at t = 0 at the next clock reading (any thread)."""
        self._clock.restart_requested = reason
        self._attend()

    def destroy(self) -> None:
        """Stop, and release the clock's jump handle."""
        self.stop()
        if self._jump_handle is not None:
            self._jump_handle.unregister()
            self._jump_handle = None

    def release(self) -> None:
        """Destroy, and remove from the node everything this runtime created on it
        (publishers, subscriptions, timer, parameter callback), so that a managed node can be
        configured again; its parameters stay declared.
        """
        self.destroy()
        node = self.node
        node.remove_on_set_parameters_callback(self._on_set_parameters)
        node.destroy_timer(self._diag_timer)
        for sub in self._subs.values():
            node.destroy_subscription(sub)
        for pub in (self.pressure.publisher, self.volume.publisher, self._pub_diag):
            node.destroy_publisher(pub)

    def _warm_up(self) -> PressureModel:
        """Build the model and run the solver once on a throw-away stream, so that the
        geometry and any JIT compilation are done before the clock starts; the model.
        Logs at once when it compiles and how long that took, and warns with the speed it
        still keeps in real time when the compiled integrator is unavailable.
        """
        log = self.node.get_logger()
        return warm_up(self._params, self.sample_rate, self.n,
                       [self._schedule.inputs[name] for name in INPUTS], log.info, log.warning)

    # --- production thread ---------------------------------------------------------------

    def _run(self) -> None:
        clock = self.node.get_clock()
        handle = clock.handle
        while not self._stop.is_set():
            self._wake.clear()
            sim_active = clock.ros_time_is_active  # once per wake-up (2-3 us a read)
            try:
                wait = self._step(handle, sim_active, clock)
                if wait > 0 and not sim_active and self._loop_ready():
                    self._run_loop()  # sleeps, produces and publishes until told otherwise
                    continue
            except Exception as exc:  # noqa: BLE001 - never let the stream die silently
                self._log.error(f'stream step failed: {type(exc).__name__}: {exc}',
                                throttle_duration_sec=1.0)
                wait = MAX_SLEEP_S
            if wait <= 0:
                continue
            if sim_active or self._clock.restart_requested:
                self._wake.wait(wait)  # set on every /clock change
            else:
                time.sleep(wait)  # system time: nothing to wait for but the due time

    def _step(self, handle: Any, sim_active: bool, clock: Any) -> float:
        """Produce what is due at the current reading of the clock (``handle`` of
        ``clock``; sim time if ``sim_active``); seconds until the next message is due.
        """
        now = self._reading = handle.get_now().nanoseconds
        if clock.ros_time_is_active != sim_active:
            # use_sim_time switched between the flag and the reading: the reading is of the
            # other clock (observed as a jump, it would restart the stream twice); read again
            return 0.0
        read_at = time.perf_counter()
        decision = self._clock.observe(now, sim_active, self._next)
        if decision.action == 'wait':
            self._waiting = True
            return MAX_SLEEP_S
        self._waiting = False
        if decision.action in ('start', 'restart'):
            if decision.reason:
                self._log.warning(f'{decision.reason}: restarting the stream (t from 0 again)')
            self._new_stream(0)
            self._log.info(f'stream started at clock t={clock_text(now)} s')
        elif decision.action == 'skip':
            self._log.warning(
                f'{decision.reason}: skipping {decision.skipped} samples, resuming at '
                f't={decision.skip_to / self.sample_rate:.6f} s (a gap in t)')
            self._skipped_window += decision.skipped
            self._new_stream(decision.skip_to)
        due = decision.due if decision.action == 'run' else self._clock.grid.due(now)
        while self._next + self.n <= due and not self._stop.is_set():
            if not self._produce_message():
                return MAX_SLEEP_S
        # until the last sample of the next message is due: from the reading above, less the
        # time spent since (one clock reading per wake-up)
        next_due = self._clock.grid.time_ns(self._next + self.n - 1)
        wait = (next_due - now) * 1e-9 - (time.perf_counter() - read_at)
        return min(MAX_SLEEP_S, max(0.0, wait))

    def _new_stream(self, first: int) -> None:
        """A stream whose sample 0 is stream index ``first``: from t = 0 with the shaft at
        angle 0, or (skipping ahead) where the shaft has turned to at the speed in force.
        """
        for event in self._schedule.reset(first):
            self._model = event[3]
        angle = 0.0
        if first and self._stream is not None:
            turned = self._schedule.inputs['speed'] * (first - self._next + 1) / self.sample_rate
            angle = math.fmod(self._stream.angle + turned, 2.0 * math.pi)
        self._stream = PressureStream(self._model, self.sample_rate, start_angle=angle)
        self._offset = self._next = first
        self._resume = None
        self._last_t = math.nan
        self.processor.restart(first)

    def _produce_message(self) -> bool:
        """Produce and publish the next N samples; False if the solver failed."""
        stream, start, n = self._stream, self._next, self.n
        end = start + n
        self._schedule.commit(end)
        if self._resume is None:
            check = getattr(self.processor, 'passes_through', None)
            direct = check is not None and check(start, n)
            k = start
        else:  # after a solver failure: samples start .. k - 1 are in the same buffers
            direct, k = self._resume_direct, self._resume
        # A message the processor passes through is written straight into the message
        # buffers; otherwise into buffers of the processor's own: what it returns is copied
        # into the message buffers, so it may return held rows as well as these.
        if direct:
            rows, volume = self.pressure.rows, self.volume.rows
        else:
            rows, volume = self._pressure_rows, self._volume_rows
        t0 = time.perf_counter()
        try:
            while k < end:
                for event in self._schedule.take(k):
                    stream.set_model(event[3])
                stop = max(k + 1, self._schedule.next_index(end))
                inputs = self._schedule.inputs
                stream.advance_rows(stop - k, inputs['speed'], inputs['inlet_pressure'],
                                    inputs['outlet_pressure'], rows, volume, k - start, k)
                k = stop
        except Exception as exc:  # noqa: BLE001 - keep streaming, report in diagnostics
            self._solver_error = f'{type(exc).__name__}: {exc}'
            self._solver_errors_window += 1
            self._log.error(f'solver failed at sample {k}: {self._solver_error}',
                            throttle_duration_sec=1.0)
            self._resume, self._resume_direct = k, direct  # go on from k, into the same rows
            return False
        finally:
            self._compute_s += time.perf_counter() - t0
        self._next, self._resume = end, None
        self.samples += n
        held = hold_nonfinite(rows, volume, self._last_good,
                              self._schedule.inputs['inlet_pressure'])
        if held:
            self._replaced += held
            self._replaced_window += held
            self._log.error('solver gave a non-finite pressure for an existing cell: holding '
                            'the last finite value', throttle_duration_sec=1.0)
        self._last_t = float(rows[-1, 0])
        if direct:
            self.pressure.publish()
            self.volume.publish()
        else:
            for p_rows, v_rows in self.processor.process(rows, start, volume):
                self.pressure.publish(p_rows)
                self.volume.publish(v_rows)
        self.messages += 1
        return True

    @property
    def last_t(self) -> float:
        """Stream time of the last sample produced, s since the stream start (that of its
        first sample before the first message).
        """
        with self._count_lock:
            if self._in_loop and self._loop.io[loop.MESSAGES]:
                return float(self._loop.io[loop.NEXT] - 1) / self.sample_rate
            last = self._last_t
        return last if math.isfinite(last) else self._offset / self.sample_rate

    def _progress(self) -> tuple[int, int, int]:
        """Messages and samples produced so far, and the messages of the compiled loop (a
        running loop's included).
        """
        with self._count_lock:
            done = int(self._loop.io[loop.MESSAGES]) if self._in_loop else 0
            return (self.messages + done, self.samples + done * self.n,
                    self.loop_messages + done)

    # --- the compiled publishing loop (production thread) --------------------------------

    def _make_loop(self, wanted: bool, scratch: PressureStream) -> loop.LoopState | None:
        """The compiled loop's state, compiled now (or loaded from the cache) on ``scratch``
        with the types of production; None if not ``wanted`` or not available.
        """
        if not wanted:
            return None
        if not jit.ENABLED:
            self._log.info('compiled_loop: not in use without numba; publishing from Python')
            return None
        exact = loop.exact_grid(self.sample_rate)
        if exact is None:
            self._log.info(f'compiled_loop: sample_rate {self.sample_rate!r} is not a short '
                           'enough fraction for its integer clock; publishing from Python')
            return None
        # late by up to half the backlog, the loop catches up itself (as Python would);
        # beyond, Python's skip rule decides
        try:
            publish = rcl_publish_address()
        except (OSError, RuntimeError, AttributeError) as exc:
            self._log.warning(f'compiled_loop: rcl_publish_serialized_message not found '
                              f'({exc}); publishing from Python')
            return None
        state = loop.LoopState(0, *exact, self.n, round(MAX_BACKLOG_S / 2 * 1e9),
                               max(1, round(LOOP_S / self.message_period)),
                               round(MAX_SLEEP_S * 1e9), publish)
        self._loop_publishers = np.array([self.pressure.publisher.handle.pointer,
                                          self.volume.publisher.handle.pointer], dtype=np.int64)
        self._loop_messages = np.array([self.pressure.serialized.ctypes.data,
                                        self.volume.serialized.ctypes.data], dtype=np.int64)
        args = scratch.rows_kernel_arguments(self.n, *(self._schedule.inputs[name]
                                                       for name in INPUTS))
        if not jit.is_cached([loop.publish_loop]):
            self._log.info('compiling the publishing loop (once per version of the source, a '
                           'few seconds; `igp-sim precompile` does it ahead)')
        state.call()  # returns at once: compiles and publishes nothing
        loop.publish_loop(state.ctrl, state.io, state.grid, state.functions,
                          self._loop_publishers, self._loop_messages, state.ts, *args,
                          self.sample_rate, self.pressure.rows, self.volume.rows,
                          np.full(2, math.nan), 0.0, *loop.NO_SENSOR)
        return state

    def _attend(self) -> None:
        """Wake the production thread, and call the compiled loop back (any thread).

        The flag is raised before the caller reads the clock, and the lock (a full memory
        barrier) keeps that order; the loop reads the clock before the flag. So a change
        read at clock time T finds the loop either back in Python or having produced only
        samples due before T.
        """
        if self._loop is not None:
            self._loop.call()
            with self._fence_lock:
                pass
        self._wake.set()

    def _loop_ready(self) -> bool:
        """Whether the compiled loop may take the stream over for its next run: system
        time, no change queued or restart asked for, a processor that passes the run's
        messages through, the inputs in force (then ``_loop_args`` are the stream's).
        """
        state, stream = self._loop, self._stream
        if (state is None or stream is None or self._resume is not None or
                self._stop.is_set() or self._clock.restart_requested):
            return False
        state.ctrl[loop.ATTENTION] = 0  # a change from now on calls the loop back
        with self._fence_lock:
            pass
        end = self._next + self.n * int(state.grid[loop.MAX_MESSAGES])
        if self._schedule.next_index(end) < end or self._clock.restart_requested:
            return False
        check = getattr(self.processor, 'passes_through', None)
        if check is not None and check(self._next, end - self._next):
            sensor = None
        else:
            sensing = getattr(self.processor, 'loop_sensor', None)
            sensor = sensing(self._next, end - self._next) if sensing is not None else None
            if sensor is None:
                return False
        inputs = self._schedule.inputs
        args = stream.rows_kernel_arguments(self.n, inputs['speed'], inputs['inlet_pressure'],
                                            inputs['outlet_pressure'])
        if args is None:
            return False
        self._loop_args = args
        self._loop_sensor = loop.NO_SENSOR if sensor is None else sensor
        state.grid[loop.SENSE] = sensor is not None
        return True

    def _run_loop(self) -> None:
        """Run the compiled loop from the next message until it returns, and account for
        what it did as ``_produce_message`` would have.
        """
        state, stream, n = self._loop, self._stream, self.n
        io = state.io
        io[:] = 0
        io[loop.NEXT] = self._next
        io[loop.FIRST] = first = stream.samples_produced
        io[loop.LAST_NOW] = self._reading  # (the loop returns on any reading before it)
        state.grid[loop.START_NS] = self._clock.grid.start_ns
        code = loop.LIMIT
        with self._count_lock:
            self._in_loop = True
        try:
            # (holding the handles: the publishers cannot be destroyed under the loop)
            with self.pressure.publisher.handle, self.volume.publisher.handle:
                code = loop.publish_loop(
                    state.ctrl, io, state.grid, state.functions, self._loop_publishers,
                    self._loop_messages, state.ts, *self._loop_args, self.sample_rate,
                    self.pressure.rows, self.volume.rows, self._last_good,
                    self._schedule.inputs['inlet_pressure'], *self._loop_sensor)
        finally:
            with self._count_lock:
                short = code == loop.SLOTS and io[loop.LAST_COUNT] < n
                last = (int(io[loop.LAST_COUNT]), n) if short else (0, 0)
                stream.rows_kernel_done(int(io[loop.FIRST]) - first, *last)
                messages = int(io[loop.MESSAGES])
                self.messages += messages
                self.loop_messages += messages
                self.samples += messages * n
                self._next = int(io[loop.NEXT])
                if messages:
                    self._last_t = float(self.pressure.rows[-1, 0])
                if short:  # the message goes on in Python, in the same buffers
                    self._resume, self._resume_direct = self._next + last[0], True
                self._compute_s += int(io[loop.COMPUTE_NS]) * 1e-9
                self._clock.last_now_ns = max(self._clock.last_now_ns, int(io[loop.LAST_NOW]))
                self._in_loop = False
        self._schedule.commit(self._next + (n if short else 0))
        held = int(io[loop.HELD])
        if held:
            self._replaced += held
            self._replaced_window += held
            self._log.error('solver gave a non-finite pressure for an existing cell: holding '
                            'the last finite value', throttle_duration_sec=1.0)
        if code == loop.PUBLISH_FAILED:
            self._log.error(f'publishing failed (rcl return code {int(io[loop.PUBLISH_RC])})',
                            throttle_duration_sec=1.0)

    # --- inputs (executor thread) --------------------------------------------------------

    def due_now(self) -> int:
        """Stream index of the first sample after the current clock time (0 before start).

        Every change (input, parameter, fault) takes its sample index from here, so the
        compiled loop is called back first: it then produces no sample after this reading.
        """
        self._attend()
        grid = self._clock.grid
        return 0 if grid is None else grid.due(self.node.get_clock().now().nanoseconds)

    def queue_input(self, name: str, value: float) -> None:
        """Apply input ``name`` from the first sample after the current clock time."""
        self._schedule.add(self.due_now(), 'input', name, float(value))

    def _check_speed(self, value: Any, allow_reverse: bool) -> float:
        """``value`` as a valid speed, rad/s; the refusal quotes the range that applies."""
        if allow_reverse:
            return validate_value('speed', value)
        row = spec('speed')
        try:
            number = validate_value('speed', value)
        except ParameterError as exc:
            raise ParameterError(str(exc).replace(row.range_text, f'[0, {row.high:g}]') +
                                 ' (negative only with allow_reverse true)') from None
        if number < 0:
            raise ParameterError(
                f'speed {value!r} rad/s is negative (reverse rotation); valid: '
                f'[0, {row.high:g}] rad/s unless allow_reverse is true')
        return number

    def _on_input(self, name: str, value: float) -> None:
        try:
            if name == 'speed':
                value = self._check_speed(value, self._allow_reverse)
            else:
                value = validate_value(name, value)
        except ParameterError as exc:
            self._reject(name, value, str(exc))
            return
        self.queue_input(name, value)

    def _reject(self, name: str, value: Any, reason: str) -> None:
        self._rejected[name] += 1
        self._rejected_window += 1
        now = time.monotonic()
        last, suppressed = self._warned.get(name, (-math.inf, 0))
        if now - last < WARN_THROTTLE_S:
            self._warned[name] = (last, suppressed + 1)
            return
        more = f' ({suppressed} more rejected since the last warning)' if suppressed else ''
        self._log.warning(
            f'{self._subs[name].topic_name}: rejected {value!r}: {reason}; keeping '
            f'{self._schedule.latest(name):g} {spec(name).unit}{more}')
        self._warned[name] = (now, 0)

    def _on_set_parameters(self, parameters: list[Any]) -> SetParametersResult:
        try:
            changes = ros_params.validate_changes(parameters, _ALL_NAMES)
            allow_reverse = changes.get('allow_reverse', self._allow_reverse)
            if 'speed' in changes:
                self._check_speed(changes['speed'], allow_reverse)
            elif not allow_reverse and self._schedule.latest('speed') < 0:
                raise ParameterError(
                    f'cannot set allow_reverse false while the speed is '
                    f'{self._schedule.latest("speed"):g} rad/s; set a speed >= 0 first')
            model = {k: v for k, v in changes.items() if k in _MODEL_NAMES}
            params = self._params.replace(**model) if model else self._params
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if set(model) - set(INPUTS):
            # Build the model here, not in the stream: a set that the core cannot build is
            # rejected. Only live parameters can change, so the geometry is reused (cheap).
            try:
                built = self._model.with_parameters(params)
            except Exception as exc:  # noqa: BLE001 - reported to the caller
                return SetParametersResult(
                    successful=False, reason=f'the pump model cannot be built with '
                    f'{", ".join(f"{k}={v!r}" for k, v in model.items())}: {exc}')
            self._model = built
            self._schedule.add(self.due_now(), 'model', '', built)
        self._allow_reverse = allow_reverse
        self._params = params
        if 'hardware_id' in changes:
            self._hardware_id = changes['hardware_id']
        for name in INPUTS:
            if name in changes:
                self.queue_input(name, changes[name])
        return SetParametersResult(successful=True)

    # --- diagnostics (executor thread) ---------------------------------------------------

    def diagnostic_status(self) -> DiagnosticStatus:
        """The stream's status now; counters over the window since the last call."""
        now_ns = self.node.get_clock().now().nanoseconds
        wall, cpu, produced0, compute0, sim_now0 = self._window
        messages, produced, loop_messages = self._progress()
        wall1, cpu1 = time.monotonic(), time.process_time()
        sim_now = now_ns * 1e-9
        d_sim = (produced - produced0) / self.sample_rate
        d_clock = None if sim_now0 is None else sim_now - sim_now0
        rtf = d_sim / d_clock if d_clock else math.nan
        d_compute = self._compute_s - compute0
        speedup = d_sim / d_compute if d_compute > 0 else math.nan
        cpu_percent = 100.0 * (cpu1 - cpu) / max(wall1 - wall, 1e-9)
        stream, grid, sc = self._stream, self._clock.grid, self._clock
        started = stream is not None and grid is not None
        if started:
            # clock now - (stream start + t of the last published sample); before the first
            # message, the stream start (t = 0). Differences in integer ns: no rounding of the
            # clock's epoch seconds.
            lag = max(0.0, (now_ns - grid.start_ns) * 1e-9 - self.last_t)
        else:
            lag = 0.0
        solver = stream.status if started else 'not started'

        level, problems = DiagnosticStatus.OK, []
        if not started or self._waiting:
            level = DiagnosticStatus.WARN
            problems.append('waiting for /clock' if self._waiting else 'not started')
        if lag > max(LAG_WARN_S, 5 * self.message_period) and not self._waiting:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{lag:.3f} s behind the clock')
        if lag > LAG_ERROR_S and not self._waiting:
            level = DiagnosticStatus.ERROR
        if started and solver != 'ok':
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'solver: {solver}')
        if self._rejected_window:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{self._rejected_window} inputs rejected')
        if self._skipped_window:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'clock leapt ahead: {self._skipped_window} samples skipped')
        if self._solver_errors_window:
            level = DiagnosticStatus.ERROR
            problems.append(f'solver failed: {self._solver_error}')
        if self._replaced_window:
            level = DiagnosticStatus.ERROR
            problems.append(f'{self._replaced_window} non-finite pressures held')
        inputs = self._schedule.inputs
        values = {
            'real_time_factor': rtf,
            'lag_s': lag,
            'samples_produced': produced,
            'messages_published': messages,
            'messages_from_compiled_loop': loop_messages,
            'samples_per_message': self.n,
            'sample_rate_hz': self.sample_rate,
            'inputs_rejected': sum(self._rejected.values()),
            **{f'rejected_{name}': count for name, count in self._rejected.items()},
            'solver_status': solver,
            'solver_speed_x_realtime': speedup,
            'cpu_percent': cpu_percent,
            'nonfinite_pressures_held': self._replaced,
            'clock_jumps': sc.jumps_back,
            'clock_source_changes': sc.source_changes,
            'clock_skips': sc.skips,
            'samples_skipped': sc.samples_skipped,
            'sim_time_s': clock_text(now_ns),
            'stream_start_s': clock_text(grid.start_ns) if started else math.nan,
            'speed_rad_s': inputs['speed'],
            'inlet_pressure_pa': inputs['inlet_pressure'],
            'outlet_pressure_pa': inputs['outlet_pressure'],
        }
        extra = getattr(self.processor, 'diagnostics', None)
        if extra is not None:
            extra_level, extra_problems, extra_values = extra()
            level = max(level, extra_level)
            problems += extra_problems
            values.update(extra_values)
        self._window = (wall1, cpu1, produced, self._compute_s, sim_now if started else None)
        self._rejected_window = self._replaced_window = self._solver_errors_window = 0
        self._skipped_window = 0
        return DiagnosticStatus(
            level=level, name=self.node.get_fully_qualified_name(),
            message='; '.join(problems) if problems else 'ok', hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])

    def publish_diagnostics(self) -> None:
        diag = DiagnosticArray(status=[self.diagnostic_status()])
        diag.header.stamp = self.node.get_clock().now().to_msg()
        self._pub_diag.publish(diag)


def clock_text(ns: int) -> str:
    """A clock time in s, exact to the ns (a double would round epoch seconds to 0.24 us)."""
    sign, ns = ('-', -ns) if ns < 0 else ('', ns)
    return f'{sign}{ns // 10**9}.{ns % 10**9:09d}'


def _text(value: Any) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.9g}'
    return str(value)


#: The hook's type, for annotations: rows, first index, volume -> row pairs to publish.
ProcessFunction = Callable[[np.ndarray, int, np.ndarray],
                           Sequence[tuple[np.ndarray, np.ndarray]]]


def rcl_publish_address() -> int:
    """Address of ``rcl_publish_serialized_message`` in the rcl library that rclpy loaded."""
    try:
        lib = ctypes.CDLL('librcl.so')  # the one already loaded, by its soname
    except OSError:  # not on the search path: find the loaded one by its path
        with open('/proc/self/maps') as maps:
            paths = {line.split()[-1] for line in maps if line.rstrip().endswith('/librcl.so')}
        if not paths:
            raise RuntimeError('librcl.so is not loaded: is rclpy imported?') from None
        lib = ctypes.CDLL(paths.pop())
    return ctypes.cast(lib.rcl_publish_serialized_message, ctypes.c_void_p).value
