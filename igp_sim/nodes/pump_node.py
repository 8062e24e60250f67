"""pump_node: the trapped-oil pressures of the internal gear pump as a live sensor stream.

A thin ROS 2 adapter over ``igp_sim.core.stream.PressureStream``. Interface (relative names):

- subscribes ``speed`` (rad/s, REP 103), ``inlet_pressure``, ``outlet_pressure`` (Pa gauge),
  all ``std_msgs/Float64``; until a message arrives the parameters of the same names apply;
- publishes ``pressure`` (channels ``t,angle,p1,p2``) and ``volume`` (``t,angle,V1,V2,V``) as
  ``std_msgs/Float64MultiArray``, N samples x K channels row-major, NaN where a cell does not
  exist; and ``/diagnostics`` at 1 Hz.

Timing: the stream starts at the first reading of the node clock (wall time, or the first
non-zero ``/clock`` with ``use_sim_time``), logged as "stream started at clock t=... s" and
reported as ``stream_start_s`` in diagnostics. The ``t`` channel is simulation time since the
stream's first sample: sample k has ``t = k / sample_rate`` exactly (t = 0 first) and lies at
clock time ``start + t``; a restart (the clock jumped back) starts again from t = 0. Every
message holds exactly N = round(sample_rate / publish_rate) samples and is published as soon
as the clock has passed its last sample. An input (message or parameter) received at clock
time T applies from the first sample after T. The samples are a function of the clock readings
at which inputs arrive, never of when the timer fires: with ``use_sim_time`` the output is
bit-identical for the same sequence of clock ticks and inputs. See docs/pump_node.md.
"""

from __future__ import annotations

import array
import collections
import math
import signal
import sys
import threading
import time
from fractions import Fraction
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from igp_sim import ros_params
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import PRESSURE_CHANNELS, VOLUME_CHANNELS, PressureStream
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

#: Timer ticks per message period (a message waits at most 1/TICKS of a period once due).
TICKS_PER_MESSAGE = 4
#: Lag behind the clock (s) above which diagnostics say WARN / ERROR.
LAG_WARN_S = 0.1
LAG_ERROR_S = 1.0
#: Minimum interval between two warnings about the same rejected input, s (steady time).
WARN_THROTTLE_S = 1.0


def layout(channels: tuple[str, ...], n: int) -> MultiArrayLayout:
    """Layout of a message of ``n`` samples x ``len(channels)`` channels, row-major."""
    k = len(channels)
    return MultiArrayLayout(dim=[
        MultiArrayDimension(label='sample', size=n, stride=n * k),
        MultiArrayDimension(label=','.join(channels), size=k, stride=k)], data_offset=0)


class PumpNode(Node):
    """Publish the simulated transducer signals p1/p2 and cell volumes V1/V2/V."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('pump_node', **kwargs)
        values = ros_params.declare_parameters(self, ALL_PARAMETERS, READ_ONLY)
        self._params = ModelParameters.from_mapping(
            {k: v for k, v in values.items() if k in _MODEL_NAMES})
        self._allow_reverse: bool = values['allow_reverse']
        if self._params.speed < 0 and not self._allow_reverse:
            raise ParameterError(
                f'parameter speed={self._params.speed!r} rad/s is negative (reverse rotation); '
                'set allow_reverse:=true to allow it')
        self._sample_rate: float = values['sample_rate']
        self._n = max(1, round(self._sample_rate / values['publish_rate']))
        num, den = Fraction(self._sample_rate).as_integer_ratio()
        self._rate_num, self._rate_den = num, den * 10**9  # samples per ns, exact
        self._message_period = self._n / self._sample_rate
        if abs(self._message_period * values['publish_rate'] - 1.0) > 1e-9:
            self.get_logger().warning(
                f'sample_rate/publish_rate = {self._sample_rate / values["publish_rate"]:g} '
                f'is not an integer: publishing {self._n} samples per message, '
                f'{1.0 / self._message_period:g} messages/s')

        #: inputs in force at the next sample to produce
        self._inputs = {name: float(getattr(self._params, name)) for name in INPUTS}
        #: (sample index, kind, name, value), in arrival order; applied when production
        #: reaches the index
        self._events: collections.deque[tuple[int, str, str, Any]] = collections.deque()
        self._stream: PressureStream | None = None
        self._start_ns: int | None = None
        self._last_now_ns = 0
        self._partial: list[Any] = []  # chunks of the message being assembled
        self._last_good = [math.nan, math.nan]  # last finite p1, p2 (for the hold)
        self._last_t = math.nan  # t of the last published sample, s since the stream start

        # counters for diagnostics
        self._messages = 0
        self._rejected = dict.fromkeys(INPUTS, 0)
        self._rejected_window = 0
        self._replaced = 0
        self._replaced_window = 0
        self._clock_jumps = 0
        self._solver_error = ''
        self._solver_errors_window = 0
        self._compute_s = 0.0
        self._warned: dict[str, tuple[float, int]] = {}  # name -> (last warning, suppressed)
        self._window = (time.monotonic(), time.process_time(), 0, 0.0, None)

        self._model = self._warm_up()
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self._pub_pressure = self.create_publisher(Float64MultiArray, 'pressure', qos)
        self._pub_volume = self.create_publisher(Float64MultiArray, 'volume', qos)
        self._pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._layout_p = layout(PRESSURE_CHANNELS, self._n)
        self._layout_v = layout(VOLUME_CHANNELS, self._n)
        self._subs = {
            name: self.create_subscription(
                Float64, name, lambda msg, name=name: self._on_input(name, msg.data), 10)
            for name in INPUTS}
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(self._message_period / TICKS_PER_MESSAGE, self._on_tick,
                                        clock=steady)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            f'ready: {self._sample_rate:g} samples/s, {self._n} samples per message on '
            f'{self._pub_pressure.topic_name} and {self._pub_volume.topic_name}; '
            f'speed {self._inputs["speed"]:g} rad/s')

    # --- time and sample indices -------------------------------------------------------

    def _due(self, now_ns: int) -> int:
        """Number of samples with time <= ``now_ns`` (exact integer arithmetic)."""
        if self._start_ns is None or now_ns < self._start_ns:
            return 0
        return (now_ns - self._start_ns) * self._rate_num // self._rate_den + 1

    def _produced(self) -> int:
        if self._stream is None:
            return 0
        return self._stream.samples_produced

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _waiting_for_clock(self, now_ns: int) -> bool:
        return now_ns == 0 and self.get_clock().ros_time_is_active

    def _start(self, now_ns: int) -> None:
        """Start (or restart) the stream at clock time ``now_ns`` with the inputs in force."""
        while self._events:  # anything queued before the (re)start applies from sample 0
            self._apply_event(self._events.popleft())
        self._start_ns = now_ns
        self._stream = PressureStream(self._model, self._sample_rate)
        self._partial = []
        self._last_now_ns = now_ns
        self._last_t = math.nan
        self.get_logger().info(f'stream started at clock t={_clock_text(now_ns)} s')

    def _warm_up(self) -> PressureModel:
        """Build the model and run the solver once on a throw-away stream, so that the
        geometry and any JIT compilation are done before the clock starts; the model.
        Logs at once when it compiles and how long that took, and warns with the speed it
        still keeps in real time when the compiled integrator is unavailable.
        """
        from igp_sim.core.startup import warm_up
        log = self.get_logger()
        return warm_up(self._params, self._sample_rate, self._n,
                       [self._inputs[name] for name in INPUTS], log.info, log.warning)

    # --- inputs ------------------------------------------------------------------------

    def _queue(self, kind: str, name: str, value: Any) -> None:
        """Queue a change to apply from the first sample after the current clock time."""
        if self._stream is None:
            self._events.append((0, kind, name, value))
            return
        index = max(self._due(self._now_ns()), self._produced())
        if self._events:
            index = max(index, self._events[-1][0])
        self._events.append((index, kind, name, value))

    def _latest(self, name: str) -> float:
        """The last accepted value of input ``name`` (it may not have reached the stream yet)."""
        for _, kind, event_name, value in reversed(self._events):
            if kind == 'input' and event_name == name:
                return value
        return self._inputs[name]

    def _apply_event(self, event: tuple[int, str, str, Any]) -> None:
        _, kind, name, value = event
        if kind == 'input':
            self._inputs[name] = value
        else:  # a new model (built when the parameters were set), from the next cell birth
            if self._stream is not None:
                self._stream.set_model(value)

    def _check_speed(self, value: float, allow_reverse: bool) -> None:
        if value < 0 and not allow_reverse:
            raise ParameterError(
                f'speed {value!r} rad/s is negative (reverse rotation); valid: '
                f'[0, {spec("speed").high:g}] rad/s unless allow_reverse is true')

    def _on_input(self, name: str, value: float) -> None:
        try:
            value = validate_value(name, value)
            if name == 'speed':
                self._check_speed(value, self._allow_reverse)
        except ParameterError as exc:
            self._reject(name, value, str(exc))
            return
        self._queue('input', name, float(value))

    def _reject(self, name: str, value: Any, reason: str) -> None:
        self._rejected[name] += 1
        self._rejected_window += 1
        now = time.monotonic()
        last, suppressed = self._warned.get(name, (-math.inf, 0))
        if now - last < WARN_THROTTLE_S:
            self._warned[name] = (last, suppressed + 1)
            return
        more = f' ({suppressed} more rejected since the last warning)' if suppressed else ''
        self.get_logger().warning(
            f'{self._subs[name].topic_name}: rejected {value!r}: {reason}; keeping '
            f'{self._latest(name):g} {spec(name).unit}{more}')
        self._warned[name] = (now, 0)

    def _on_set_parameters(self, parameters: list[Any]) -> SetParametersResult:
        try:
            changes = ros_params.validate_changes(parameters, _ALL_NAMES)
            allow_reverse = changes.get('allow_reverse', self._allow_reverse)
            if 'speed' in changes:
                self._check_speed(changes['speed'], allow_reverse)
            elif not allow_reverse and self._latest('speed') < 0:
                raise ParameterError(
                    f'cannot set allow_reverse false while the speed is '
                    f'{self._latest("speed"):g} rad/s; set a speed >= 0 first')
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
            self._queue('params', '', built)
        self._allow_reverse = allow_reverse
        self._params = params
        for name in INPUTS:
            if name in changes:
                self._queue('input', name, float(changes[name]))
        return SetParametersResult(successful=True)

    # --- production --------------------------------------------------------------------

    def _on_tick(self) -> None:
        now_ns = self._now_ns()
        if self._stream is None:
            if self._waiting_for_clock(now_ns):
                return
            self._start(now_ns)
        elif now_ns < self._last_now_ns - int(self._message_period * 1e9):
            self._clock_jumps += 1
            self.get_logger().warning(
                f'the clock jumped back by {(self._last_now_ns - now_ns) * 1e-9:.6f} s: '
                'restarting the stream (t from 0 again)')
            self._start(now_ns)
        self._last_now_ns = max(self._last_now_ns, now_ns)
        due = self._due(now_ns)
        # Catching up, yield to the input callbacks every half period: an input is stamped
        # when it is taken, so waiting inputs would otherwise apply late.
        deadline = time.perf_counter() + max(0.002, 0.5 * self._message_period)
        while self._stream.samples_produced - self._partial_len() + self._n <= due:
            if not self._produce_message():
                break
            if time.perf_counter() > deadline:  # the rest on the next tick (4 per period)
                break

    def _partial_len(self) -> int:
        return sum(len(c) for c in self._partial)

    def _produce_message(self) -> bool:
        """Produce and publish the next N samples; False if the solver failed."""
        stream = self._stream
        start = stream.samples_produced - self._partial_len()
        end = start + self._n
        t0 = time.perf_counter()
        try:
            k = stream.samples_produced
            while k < end:
                while self._events and self._events[0][0] <= k:
                    self._apply_event(self._events.popleft())
                stop = min(end, self._events[0][0]) if self._events else end
                self._partial.append(stream.advance(
                    stop - k, self._inputs['speed'], self._inputs['inlet_pressure'],
                    self._inputs['outlet_pressure']))
                k = stream.samples_produced
        except Exception as exc:  # noqa: BLE001 - keep streaming, report in diagnostics
            self._solver_error = f'{type(exc).__name__}: {exc}'
            self._solver_errors_window += 1
            self.get_logger().error(f'solver failed at sample {stream.samples_produced}: '
                                    f'{self._solver_error}', throttle_duration_sec=1.0)
            return False
        finally:
            self._compute_s += time.perf_counter() - t0
        chunks, self._partial = self._partial, []
        if len(chunks) == 1:
            p_rows, v_rows = chunks[0].pressure_rows(), chunks[0].volume_rows()
        else:
            p_rows = np.concatenate([c.pressure_rows() for c in chunks])
            v_rows = np.concatenate([c.volume_rows() for c in chunks])
        # t = k / sample_rate exactly (a correctly rounded division, not an accumulated or
        # multiplied step), the same on both topics
        p_rows[:, 0] = v_rows[:, 0] = np.arange(start, end) / self._sample_rate
        self._hold_nonfinite(p_rows, v_rows)
        self._publish(self._pub_pressure, self._layout_p, p_rows)
        self._publish(self._pub_volume, self._layout_v, v_rows)
        self._messages += 1
        self._last_t = float(p_rows[-1, 0])
        return True

    def _hold_nonfinite(self, p_rows: np.ndarray, v_rows: np.ndarray) -> None:
        """Never publish a non-finite pressure for an existing cell: hold the last good one."""
        for cell in (0, 1):
            p = p_rows[:, 2 + cell]
            finite = np.isfinite(p)
            bad = ~finite & np.isfinite(v_rows[:, 2 + cell])
            if bad.any():
                self._replaced += int(bad.sum())
                self._replaced_window += int(bad.sum())
                last = self._last_good[cell]
                if not math.isfinite(last):
                    last = self._inputs['inlet_pressure']
                for i in np.flatnonzero(bad | finite):
                    if finite[i]:
                        last = p[i]
                    else:
                        p[i] = last
                self.get_logger().error(
                    f'solver gave a non-finite p{cell + 1} for an existing cell: holding the '
                    'last finite value', throttle_duration_sec=1.0)
            if finite.any():
                self._last_good[cell] = float(p[finite][-1])

    def _publish(self, publisher: Any, lay: MultiArrayLayout, rows: np.ndarray) -> None:
        msg = Float64MultiArray(layout=lay)
        data = array.array('d')
        data.frombytes(np.ascontiguousarray(rows, dtype=np.float64).tobytes())
        msg.data = data
        publisher.publish(msg)

    # --- diagnostics -------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        now_ns = self._now_ns()
        wall, cpu, produced0, compute0, sim_now0 = self._window
        wall1, cpu1, produced = time.monotonic(), time.process_time(), self._produced()
        sim_now = now_ns * 1e-9
        d_sim = (produced - produced0) / self._sample_rate
        d_clock = None if sim_now0 is None else sim_now - sim_now0
        rtf = d_sim / d_clock if d_clock else math.nan
        d_compute = self._compute_s - compute0
        speedup = d_sim / d_compute if d_compute > 0 else math.nan
        cpu_percent = 100.0 * (cpu1 - cpu) / max(wall1 - wall, 1e-9)
        started = self._stream is not None
        if started:
            # clock now - (stream start + t of the last published sample); before the first
            # message, the stream start (t = 0). Differences in integer ns: no rounding of the
            # clock's epoch seconds.
            last = self._last_t if math.isfinite(self._last_t) else 0.0
            lag = max(0.0, (now_ns - self._start_ns) * 1e-9 - last)
        else:
            lag = 0.0
        solver = self._stream.status if started else 'not started'

        level, problems = DiagnosticStatus.OK, []
        if not started:
            level = DiagnosticStatus.WARN
            problems.append('waiting for /clock' if self._waiting_for_clock(now_ns)
                            else 'not started')
        if lag > max(LAG_WARN_S, 5 * self._message_period):
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{lag:.3f} s behind the clock')
        if lag > LAG_ERROR_S:
            level = DiagnosticStatus.ERROR
        if started and solver != 'ok':
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'solver: {solver}')
        if self._rejected_window:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(f'{self._rejected_window} inputs rejected')
        if self._solver_errors_window:
            level = DiagnosticStatus.ERROR
            problems.append(f'solver failed: {self._solver_error}')
        if self._replaced_window:
            level = DiagnosticStatus.ERROR
            problems.append(f'{self._replaced_window} non-finite pressures held')
        values = {
            'real_time_factor': rtf,
            'lag_s': lag,
            'samples_produced': produced,
            'messages_published': self._messages,
            'samples_per_message': self._n,
            'sample_rate_hz': self._sample_rate,
            'inputs_rejected': sum(self._rejected.values()),
            **{f'rejected_{name}': count for name, count in self._rejected.items()},
            'solver_status': solver,
            'solver_speed_x_realtime': speedup,
            'cpu_percent': cpu_percent,
            'nonfinite_pressures_held': self._replaced,
            'clock_jumps': self._clock_jumps,
            'sim_time_s': _clock_text(now_ns),
            'stream_start_s': _clock_text(self._start_ns) if started else math.nan,
            'speed_rad_s': self._inputs['speed'],
            'inlet_pressure_pa': self._inputs['inlet_pressure'],
            'outlet_pressure_pa': self._inputs['outlet_pressure'],
        }
        status = DiagnosticStatus(
            level=level, name=f'{self.get_name()}: trapped-pressure stream',
            message='; '.join(problems) if problems else 'ok', hardware_id='igp_sim',
            values=[KeyValue(key=k, value=_text(v)) for k, v in values.items()])
        diag = DiagnosticArray(status=[status])
        diag.header.stamp = self.get_clock().now().to_msg()
        self._pub_diag.publish(diag)
        self._window = (wall1, cpu1, produced, self._compute_s,
                        sim_now if started else None)
        self._rejected_window = self._replaced_window = self._solver_errors_window = 0


PARAMS_FILE_HEADER = """\
Default parameters of pump_node, generated from the table in igp_sim/parameters.py by
  python -c "from igp_sim.nodes.pump_node import params_file; print(params_file(), end='')"
(test/test_ros_params.py checks that this file equals the table). Use:
  ros2 run igp_sim pump_node --ros-args --params-file config/pump.yaml"""


def params_file() -> str:
    """``config/pump.yaml``: every parameter of the node with its default, ROS params-file form."""
    return ros_params.params_file_text(ALL_PARAMETERS, header=PARAMS_FILE_HEADER)


def parameters_markdown() -> str:
    """The parameter table of docs/pump_node.md."""
    notes = {name: 'yes, like a message on the topic' for name in INPUTS}
    notes.update({name: 'yes, from the next cell birth' for name in _MODEL_NAMES
                  if name not in READ_ONLY and name not in INPUTS})
    return ros_params.markdown_table(ALL_PARAMETERS, READ_ONLY, notes)


def _clock_text(ns: int) -> str:
    """A clock time in s, exact to the ns (a double would round epoch seconds to 0.24 us)."""
    sign, ns = ('-', -ns) if ns < 0 else ('', ns)
    return f'{sign}{ns // 10**9}.{ns % 10**9:09d}'


def _text(value: Any) -> str:
    if isinstance(value, float):
        return 'nan' if math.isnan(value) else f'{value:.9g}'
    return str(value)


def main(args: list[str] | None = None) -> int:
    """Run the node until SIGINT/SIGTERM (exit 0); a bad parameter exits with 2.

    The signals only set a flag that the spin loop checks, so that the node is never torn
    down in the middle of a callback (rclpy's own handlers shut the context down at once).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    executor = SingleThreadedExecutor()
    node = None
    try:
        node = PumpNode()
        executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ParameterError as exc:
        print(f'pump_node: error: {exc}', file=sys.stderr)
        return 2
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
