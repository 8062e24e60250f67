"""The runtime of pump_node, composable into any rclpy node (plain or managed).

``PumpRuntime(node, processor, parameters)`` wires the parts of a pump onto ``node`` and runs
their life cycle; each part does one job and is tested on its own:

- ``NodeParameters`` (``node_parameters``): the parameters, declared on the node and guarded
  by a ``ParameterGate`` (``gate``, ROS-free) before any change is taken;
- ``StreamProducer`` (``producer``): the one owner of the stream position, which produces
  and publishes what is due in Python or hands the stream to the compiled loop;
- ``InputSchedule`` and ``StreamClock`` (``schedule``, ROS-free): inputs stamped with their
  first sample, and the clock's decisions;
- ``StreamCounters``, ``RateWindow`` and ``stream_status`` (``stream_status``, ROS-free): what
  the stream did and the diagnostic status it makes;
- ``ArrayPublisher`` (``array_publisher``): the preallocated messages;
- a ``MessageProcessor`` (``processor``; the bench instrument, or ``PassThrough``), given a
  ``StreamTiming``, the narrow view of the stream it may use.

The runtime itself subscribes the inputs, answers parameter changes it owns (inputs, the live
model parameters, ``allow_reverse``, ``hardware_id``), publishes ``/diagnostics`` at 1 Hz, and
runs the production thread (``start``/``stop``/``restart``/``release``).

Timing guarantees (see docs/pump_node.md): sample k of a stream has ``t = k / sample_rate``
exactly and lies at clock time ``stream_start + t``; every message holds N samples and is
published once the clock has passed its last sample; an input received at clock time T applies
from the first sample after T. With ``use_sim_time`` the samples depend only on the ``/clock``
readings at which inputs arrive (lockstep runs are bit-identical). A clock that jumps back, or
switches between system and sim time, restarts the stream; a backlog of more than
``MAX_BACKLOG_S`` (a clock that leaps ahead, or a producer that fell that far behind) skips
ahead on the same grid (a gap in t, counted as ``samples_skipped``).
"""

from __future__ import annotations

import gc
import math
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64

from igp_sim.core.startup import warm_up
from igp_sim.core.stream import DELIVERY_CHANNELS, PRESSURE_CHANNELS, VOLUME_CHANNELS
from igp_sim.core.summary import interference_log_level, interference_note
from igp_sim.nodes.array_publisher import ArrayPublisher, layout
from igp_sim.nodes.gate import samples_per_message
from igp_sim.nodes.input_qos import INPUT_QOS
from igp_sim.nodes.node_parameters import NodeParameters
from igp_sim.nodes.processor import MessageProcessor, PassThrough
from igp_sim.nodes.producer import INPUTS, MAX_BACKLOG_S, MAX_SLEEP_S, StreamProducer
from igp_sim.nodes.schedule import InputSchedule
from igp_sim.nodes.stream_status import (
    RateWindow,
    StreamCounters,
    StreamReport,
    stream_status,
    value_text,
)
from igp_sim.nodes.throttle import WarningThrottle
from igp_sim.parameters import (
    MODEL_PARAMETERS,
    NODE_PARAMETERS,
    ModelParameters,
    ParameterError,
    spec,
)

__all__ = ['ALL_PARAMETERS', 'INPUTS', 'MAX_BACKLOG_S', 'READ_ONLY', 'PumpRuntime', 'layout']

#: Every parameter of the runtime, in table order.
ALL_PARAMETERS = MODEL_PARAMETERS + NODE_PARAMETERS

#: Parameters fixed at start (``live=False`` in the table): the gear and side-plate geometry
#: cannot change on a running pump, and sample_rate/publish_rate define the sample grid and the
#: message size that consumers rely on.
READ_ONLY = frozenset(row.name for row in ALL_PARAMETERS if not row.live)

_MODEL_NAMES = frozenset(p.name for p in MODEL_PARAMETERS)

#: History of the pressure and volume publishers: this long in messages, s, at least
#: HISTORY_MIN messages.
HISTORY_S = 2.0
HISTORY_MIN = 100
#: Minimum interval between two warnings about the same rejected input, s (steady time).
WARN_THROTTLE_S = 1.0


class Timing:
    """The ``StreamTiming`` a processor is given: the producer's position on the node clock."""

    def __init__(self, producer: StreamProducer, now_ns: Callable[[], int],
                 attend: Callable[[], None]) -> None:
        self._producer, self._now_ns, self._attend = producer, now_ns, attend
        self.sample_rate, self.n = producer.sample_rate, producer.n

    def due_now(self) -> int:
        """Stream index of the first sample after the current clock time (0 before start).

        Every change (input, parameter, fault) takes its sample index from here, so the
        compiled loop is called back first: it then produces no sample after this reading.
        """
        self._attend()
        return self._producer.due(self._now_ns())

    def restart(self, reason: str = 'restart requested') -> None:
        """Restart the stream at t = 0 at the next clock reading (any thread)."""
        self._producer.clock.restart_requested = reason
        self._attend()

    @property
    def last_t(self) -> float:
        return self._producer.last_t


class PumpRuntime:
    """Clock, sample grid, inputs, production thread, publishing and diagnostics of a pump.

    ``parameters`` are the node's declared parameters (default: the runtime's rows, declared
    here); a bad start-up value raises ``ParameterError`` listing every problem.
    """

    def __init__(self, node: Node, processor: MessageProcessor | None = None,
                 parameters: NodeParameters | None = None) -> None:
        self.node = node
        self._log = node.get_logger()
        if parameters is None:
            parameters = NodeParameters(node, ALL_PARAMETERS, READ_ONLY)
        self.parameters = parameters
        values = parameters.start_values()
        self.processor: MessageProcessor = processor or PassThrough()
        self._params = ModelParameters.from_mapping(
            {k: v for k, v in values.items() if k in _MODEL_NAMES})
        self._hardware_id: str = values['hardware_id']
        self.sample_rate: float = values['sample_rate']
        self.n = samples_per_message(self.sample_rate, values['publish_rate'])
        self.message_period = self.n / self.sample_rate
        if abs(self.message_period * values['publish_rate'] - 1.0) > 1e-9:
            self._log.warning(
                f'sample_rate/publish_rate = {self.sample_rate / values["publish_rate"]:g} '
                f'is not an integer: publishing {self.n} samples per message, '
                f'{1.0 / self.message_period:g} messages/s')
        self._schedule = InputSchedule({name: float(getattr(self._params, name))
                                        for name in INPUTS})
        self.counters = StreamCounters(INPUTS)
        self._rates = RateWindow()
        self._rejections = WarningThrottle(self._log.warning, WARN_THROTTLE_S,
                                           'more rejected since the last warning')
        self._circuit_notes = WarningThrottle(self._log.warning, WARN_THROTTLE_S)

        log = self.node.get_logger()
        self._model = warm_up(self._params, self.sample_rate, self.n,
                              [self._schedule.inputs[name] for name in INPUTS],
                              log.info, log.warning)
        note = interference_note(self._model)
        if note:  # the pair interferes: say how much of the cells it seals off
            getattr(self._log, interference_log_level(self._model))(note)
        # HISTORY_S of messages (at least 100): after a stall of the node, its catch-up burst
        # (at most MAX_BACKLOG_S of messages) is not overwritten before a reliable subscriber,
        # itself stalled for up to a second, has taken it
        qos = QoSProfile(
            depth=max(HISTORY_MIN, math.ceil(HISTORY_S / self.message_period)),
            reliability=ReliabilityPolicy.RELIABLE)
        self.pressure = ArrayPublisher(node, 'pressure', PRESSURE_CHANNELS, self.n, qos)
        self.volume = ArrayPublisher(node, 'volume', VOLUME_CHANNELS, self.n, qos)
        self.delivery = ArrayPublisher(node, 'delivery', DELIVERY_CHANNELS, self.n, qos) \
            if values['publish_delivery'] else None
        self.producer = StreamProducer(self._model, self.sample_rate, self.n, self._schedule,
                                       self.processor, self.pressure, self.volume,
                                       self.delivery, self.counters, self._log,
                                       values['compiled_loop'])
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self.timing = Timing(self.producer, lambda: self.node.get_clock().now().nanoseconds,
                             self._attend)
        attach = getattr(self.processor, 'attach', None)
        if attach is not None:
            attach(self.timing)
        self._pub_diag = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._subs = {
            name: node.create_subscription(
                Float64, name, lambda msg, name=name: self._on_input(name, msg.data), INPUT_QOS)
            for name in INPUTS}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_timer = node.create_timer(1.0, self.publish_diagnostics, clock=steady,
                                             autostart=False)  # runs while started
        parameters.listen(self)
        parameters.listen(self.processor)
        # woken on every /clock change and on a switch between system and sim time
        self._jump_handle = node.get_clock().create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=lambda _jump: self._attend())
        topics = [self.pressure.topic_name, self.volume.topic_name] + \
            ([] if self.delivery is None else [self.delivery.topic_name])
        self._log.info(
            f'ready: {self.sample_rate:g} samples/s, {self.n} samples per message on '
            f'{", ".join(topics[:-1])} and {topics[-1]}; speed '
            f'{self._schedule.inputs["speed"]:g} rad/s; outlet circuit {self._params.circuit}')

    # --- what the parts report -----------------------------------------------------------

    @property
    def messages(self) -> int:
        """Messages published so far (a running compiled loop's included)."""
        return self.producer.progress()[0]

    @property
    def loop_messages(self) -> int:
        """Of ``messages``, those the compiled loop published."""
        return self.producer.progress()[2]

    @property
    def samples(self) -> int:
        return self.producer.progress()[1]

    @property
    def last_t(self) -> float:
        return self.producer.last_t

    def due_now(self) -> int:
        return self.timing.due_now()

    # --- life cycle ----------------------------------------------------------------------

    def start(self) -> None:
        """Start producing (a new stream at the next clock reading).

        First moves every object of the process so far out of the cyclic garbage collector's
        sight (``gc.freeze``, process-wide): numba, scipy and the model are some 150 000
        objects that live as long as the process, and a full collection over them held the
        GIL for 20-120 ms, stalling the production thread (messages up to 0.3 s late on a
        loaded machine); after it, a full collection takes about a millisecond. ``release``
        gives them back (``gc.unfreeze``), so that a released runtime is collected.
        """
        if self._thread is not None:
            return
        gc.collect()
        gc.freeze()
        self.producer.reset()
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
        self.timing.restart(reason)

    def destroy(self) -> None:
        """Stop, and release the clock's jump handle."""
        self.stop()
        if self._jump_handle is not None:
            self._jump_handle.unregister()
            self._jump_handle = None

    def release(self) -> None:
        """Destroy, and remove from the node everything this runtime and its processor created
        on it (publishers, subscriptions, timer, service, parameter listeners), so that a
        managed node can be configured again; its parameters stay declared. The objects that
        ``start`` froze are given back to the garbage collector and collected (the model and
        its tables are tens of MB: a managed node cycled through cleanup and configure would
        otherwise keep every one).
        """
        self.destroy()
        node = self.node
        self.parameters.unlisten(self)
        self.parameters.unlisten(self.processor)
        self.processor.release()
        node.destroy_timer(self._diag_timer)
        for sub in self._subs.values():
            node.destroy_subscription(sub)
        for pub in (self.pressure.publisher, self.volume.publisher, self._pub_diag):
            node.destroy_publisher(pub)
        if self.delivery is not None:
            node.destroy_publisher(self.delivery.publisher)
        gc.unfreeze()

    # --- production thread ---------------------------------------------------------------

    def _run(self) -> None:
        clock = self.node.get_clock()
        handle = clock.handle
        while not self._stop.is_set():
            self._wake.clear()
            sim_active = clock.ros_time_is_active  # once per wake-up (2-3 us a read)
            try:
                wait = self.step(handle, sim_active, clock)
            except Exception as exc:  # noqa: BLE001 - never let the stream die silently
                self._log.error(f'stream step failed: {type(exc).__name__}: {exc}',
                                throttle_duration_sec=1.0)
                wait = MAX_SLEEP_S
            if wait <= 0:
                continue
            if sim_active or self.producer.clock.restart_requested:
                self._wake.wait(wait)  # set on every /clock change
            else:
                time.sleep(wait)  # system time: nothing to wait for but the due time

    def step(self, handle: Any, sim_active: bool, clock: Any) -> float:
        """One wake-up of the production thread: read the clock (``handle`` of ``clock``; sim
        time if ``sim_active``) and produce what is due; seconds until the next message.
        """
        now = handle.get_now().nanoseconds
        if clock.ros_time_is_active != sim_active:
            # use_sim_time switched between the flag and the reading: the reading is of the
            # other clock (observed as a jump, it would restart the stream twice); read again
            return 0.0
        return self.producer.step(now, sim_active, self._stop)

    def _attend(self) -> None:
        """Wake the production thread, and call the compiled loop back (any thread)."""
        self.producer.call_back()
        self._wake.set()

    # --- inputs and parameters (executor thread) -----------------------------------------

    def queue_input(self, name: str, value: float) -> None:
        """Apply input ``name`` from the first sample after the current clock time."""
        self._schedule.add(self.due_now(), 'input', name, float(value))

    def _on_input(self, name: str, value: float) -> None:
        try:
            value = self.parameters.gate.input(name, value)
        except ParameterError as exc:
            self._reject(name, value, str(exc))
            return
        self._note_circuit(name, f'{self._subs[name].topic_name}: {value:g}')
        self.queue_input(name, value)

    def _note_circuit(self, name: str, what: str) -> None:
        """A throttled warning when an input has no effect in the outlet circuit in force:
        ``outlet_pressure`` with ``circuit: orifice`` (the outlet pressure is a state),
        ``load_area`` with ``circuit: fixed`` (there is no orifice).
        """
        circuit = self._params.circuit
        if name == 'outlet_pressure' and circuit == 'orifice':
            self._circuit_notes.warn(name, (
                f'{what} does not set the outlet pressure with circuit: orifice (it is a state '
                f'of the outlet circuit, on delivery); it is only the start pressure of the '
                f'next stream start; set the load with load_area'))
        elif name == 'load_area' and circuit == 'fixed':
            self._circuit_notes.warn(name, (
                f'{what} has no effect with circuit: fixed (the outlet pressure is the '
                f'outlet_pressure input); the load orifice acts with circuit: orifice'))

    def _reject(self, name: str, value: Any, reason: str) -> None:
        self.counters.reject(name)
        self._rejections.warn(name, f'{self._subs[name].topic_name}: rejected {value!r}: '
                              f'{reason}; keeping {self._schedule.latest(name):g} '
                              f'{spec(name).unit}')

    def check(self, changes: Mapping[str, Any]) -> None:
        """Refuse what a running pump cannot take: a parameter fixed at start, ``allow_reverse``
        false while the latest speed (parameter or message) is negative, and a set of live
        model parameters that the core cannot build a model with.
        """
        fixed = sorted(self.parameters.fixed & changes.keys())
        if fixed:
            raise ParameterError(
                f'parameter {fixed[0]!r} is fixed while the pump is configured (the geometry, '
                f'the sample grid or the topics); a managed node takes it after cleanup')
        if (changes.get('allow_reverse') is False and 'speed' not in changes and
                self._schedule.latest('speed') < 0):
            raise ParameterError(
                f'cannot set allow_reverse false while the speed is '
                f'{self._schedule.latest("speed"):g} rad/s; set a speed >= 0 first')
        self._built = None
        model = {k: v for k, v in changes.items() if k in _MODEL_NAMES}
        if set(model) - set(INPUTS):
            # Build the model here, not in the stream: a set that the core cannot build is
            # refused. Only live parameters can change, so the geometry is reused (cheap).
            params = self._params.replace(**model)
            try:
                self._built = (params, self._model.with_parameters(params))
            except Exception as exc:  # noqa: BLE001 - reported to the caller
                raise ParameterError(
                    f'the pump model cannot be built with '
                    f'{", ".join(f"{k}={v!r}" for k, v in model.items())}: {exc}') from None

    def apply(self, changes: Mapping[str, Any]) -> None:
        """Take accepted changes: the model from the next cell birth, inputs from the first
        sample after now.
        """
        model = {k: v for k, v in changes.items() if k in _MODEL_NAMES}
        if set(model) - set(INPUTS):
            built = getattr(self, '_built', None)
            params = self._params.replace(**model)
            if built is None or built[0] != params:
                self.check(changes)
                built = self._built
            self._params, self._model = built
            self.producer.model = self._model
            self._schedule.add(self.due_now(), 'model', '', self._model)
        elif model:
            self._params = self._params.replace(**model)
        self._built = None
        if 'hardware_id' in changes:
            self._hardware_id = changes['hardware_id']
        for name in INPUTS:
            if name in changes:
                self._note_circuit(name, f'parameter {name} = {changes[name]:g}')
                self.queue_input(name, changes[name])

    # --- diagnostics (executor thread) ---------------------------------------------------

    def diagnostic_status(self) -> DiagnosticStatus:
        """The stream's status now; counters over the window since the last call."""
        producer, c = self.producer, self.counters
        now_ns = self.node.get_clock().now().nanoseconds
        messages, produced, loop_messages = producer.progress()
        started = producer.started
        rates = self._rates.measure(now_ns * 1e-9 if started else None, produced,
                                    c.compute_s, self.sample_rate)
        sc = producer.clock
        report = StreamReport(
            now_ns=now_ns, started=started, waiting=producer.waiting,
            lag_s=producer.lag(now_ns), message_period=self.message_period,
            solver=producer.stream.status if started else 'not started',
            messages=messages, samples=produced, loop_messages=loop_messages, n=self.n,
            sample_rate=self.sample_rate, rates=rates, counters=c,
            clock={'clock_jumps': sc.jumps_back, 'clock_source_changes': sc.source_changes,
                   'clock_skips': sc.skips, 'stream_fell_behind': sc.falls_behind,
                   'samples_skipped': sc.samples_skipped},
            stream_start_ns=sc.grid.start_ns if started else None,
            inputs=self._inputs_in_force(started))
        level, problems, values = stream_status(report)
        extra_level, extra_problems, extra_values = self.processor.diagnostics()
        if isinstance(extra_level, bytes):  # a DiagnosticStatus constant
            extra_level = int.from_bytes(extra_level, 'little')
        level = max(level, extra_level)
        problems += extra_problems
        values.update(extra_values)
        c.end_window()
        return DiagnosticStatus(
            level=bytes([level]), name=self.node.get_fully_qualified_name(),
            message='; '.join(problems) if problems else 'ok', hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=value_text(v)) for k, v in values.items()])

    def _inputs_in_force(self, started: bool) -> dict[str, float]:
        """The inputs in force, the outlet pressure the orifice circuit's state."""
        inputs = dict(self._schedule.inputs)
        if started and self._params.circuit == 'orifice':
            inputs['outlet_pressure'] = self.producer.stream.outlet_pressure
        return inputs

    def publish_diagnostics(self) -> None:
        diag = DiagnosticArray(status=[self.diagnostic_status()])
        diag.header.stamp = self.node.get_clock().now().to_msg()
        self._pub_diag.publish(diag)
