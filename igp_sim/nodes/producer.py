"""The one owner of pump_node's stream position: what is due, producing it, publishing it.

``StreamProducer`` holds the stream (``PressureStream``), its clock decisions
(``StreamClock``), the index of the next sample and where a message the solver failed in goes
on. At each clock reading of the production thread (``step``) it starts, restarts or skips
the stream as the clock says and produces every message that is due, in Python
(``_produce_message``: the samples through the processor, then the message buffers; the
delivery rows straight into theirs), or
hands the stream to the compiled publishing loop for up to ``LOOP_S`` (``_run_loop``), which
produces the same bytes and returns the position it reached. Both paths go through the same
position (``_next``) and the same counters, so the stream never has two owners.

Any thread may ask for the sample index a change takes effect at (``due``: the loop is called
back first, so it produces no sample after that reading) and for the time of the last sample
(``last_t``).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from typing import Any

import numpy as np

from igp_sim.core import jit
from igp_sim.core.hold import hold_nonfinite
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream import DELIVERY_CHANNELS, PressureStream, StreamState
from igp_sim.nodes import publishing_loop as loop
from igp_sim.nodes.array_publisher import ArrayPublisher, rcl_publish_address
from igp_sim.nodes.processor import MessageProcessor
from igp_sim.nodes.schedule import InputSchedule, StreamClock
from igp_sim.nodes.stream_status import StreamCounters, clock_text
from igp_sim.nodes.throttle import WarningThrottle, kind_of

__all__ = ['INPUTS', 'LOOP_S', 'MAX_BACKLOG_S', 'MAX_SLEEP_S', 'StreamProducer']

#: Inputs that arrive as messages as well as parameters; they take effect at the next sample.
#: ``load_area`` acts with ``circuit: orifice`` only; ``outlet_pressure`` with ``circuit: fixed``
#: only (with ``orifice`` it is the circuit's start at a stream start).
INPUTS = ('speed', 'inlet_pressure', 'outlet_pressure', 'load_area')
#: Most simulated time the node catches up after falling behind, s; a clock that leaps further
#: ahead is skipped (the stream resumes at the new time, on the same grid).
MAX_BACKLOG_S = 1.0
#: Longest sleep of the production thread, s (it is woken on every /clock change anyway).
MAX_SLEEP_S = 0.1
#: Longest run of the compiled publishing loop before Python's bookkeeping, s.
LOOP_S = 0.1
#: Shortest interval between two warnings of the same kind about the clock, s (steady time):
#: two /clock publishers fighting make a restart per tick.
CLOCK_WARN_S = 2.0


class StreamProducer:
    """Produce and publish a pump's messages on its sample grid (see the module docstring).

    ``model`` is the model a new stream starts with (the runtime sets the latest one built);
    ``pressure`` and ``volume`` are the message buffers, ``delivery`` the third (None: not
    published, and the stream computes flow and torque only if its circuit needs them);
    ``log`` has the methods of an rclpy logger (``info``, ``warning``, ``error`` with
    ``throttle_duration_sec``).

    The delivery rows are written with the pressures, into the delivery message's buffer
    (the processor never sees them: the bench instrument acts on ``pressure``), and published
    after ``pressure`` and ``volume`` as each message is produced.
    """

    def __init__(self, model: PressureModel, sample_rate: float, n: int,
                 schedule: InputSchedule, processor: MessageProcessor,
                 pressure: ArrayPublisher, volume: ArrayPublisher,
                 delivery: ArrayPublisher | None, counters: StreamCounters,
                 log: Any, compiled_loop: bool) -> None:
        self.model = model
        self.sample_rate, self.n = sample_rate, n
        self.message_period = n / sample_rate
        self.schedule, self.processor, self.counters = schedule, processor, counters
        self.pressure, self.volume, self.delivery = pressure, volume, delivery
        self._delivery_rows = (np.zeros((n, len(DELIVERY_CHANNELS))) if delivery is None
                               else delivery.rows)
        self._log = log
        self.clock = StreamClock(sample_rate, n, tolerance_ns=int(self.message_period * 1e9),
                                 max_backlog_s=MAX_BACKLOG_S)
        self.stream: PressureStream | None = None
        self._offset = 0  # stream index of the stream's sample 0 (after a skip ahead)
        self._next = 0  # stream index of the next sample to produce
        self._resume: int | None = None  # where a message the solver failed in goes on
        self._resume_direct = False  # ... and whether it was being written into the messages
        self._last_good = np.full(2, math.nan)  # last finite p1, p2 (for the hold)
        self._last_t = math.nan  # t of the last published sample, s since the stream start
        self.waiting = False  # sim time and no /clock yet
        self._clock_warnings = WarningThrottle(log.warning, CLOCK_WARN_S)

        self._pressure_rows = np.zeros_like(pressure.rows)
        self._volume_rows = np.zeros_like(volume.rows)
        # compile the writing of samples into these very arrays now, not at t = 0 (the
        # message buffers and the processor's input buffers; their numba types are those of
        # production), on a throw-away stream
        scratch = self._stream(0.0)
        for p_rows, v_rows in ((pressure.rows, volume.rows),
                               (self._pressure_rows, self._volume_rows)):
            self._advance(scratch, 1, p_rows, v_rows, 0, None)
            hold_nonfinite(p_rows, v_rows, np.full(2, math.nan), 0.0)
        self._loop = self._make_loop(compiled_loop, scratch)
        self._loop_args: StreamState | None = None  # (the stream's hand_over)
        self._loop_sensor: tuple | None = None
        self._reading = 0  # the production thread's last clock reading, ns
        self._in_loop = False
        self._count_lock = threading.Lock()  # the counters while the loop runs
        self._fence_lock = threading.Lock()  # (see call_back)

    def _inputs(self) -> tuple[float, float, float, float]:
        """speed, inlet pressure, outlet pressure and load area in force."""
        inputs = self.schedule.inputs
        return (inputs['speed'], inputs['inlet_pressure'], inputs['outlet_pressure'],
                inputs['load_area'])

    def _stream(self, angle: float) -> PressureStream:
        """A new stream of the model in force from ``angle``: with flow and torque when they
        are published or the outlet circuit needs them.
        """
        return PressureStream(self.model, self.sample_rate, start_angle=angle,
                              delivery=self.delivery is not None or
                              self.model.params.circuit == 'orifice')

    def _advance(self, stream: PressureStream, count: int, p_rows: np.ndarray,
                 v_rows: np.ndarray, row: int, index: int | None) -> None:
        """``count`` samples of ``stream`` at the inputs in force into rows ``row ..`` of
        ``p_rows``, ``v_rows`` and the delivery rows.
        """
        speed, p_in, p_out, load_area = self._inputs()
        stream.advance_rows(count, speed, p_in, p_out, p_rows, v_rows, row, index,
                            delivery_rows=self._delivery_rows, load_area=load_area)

    # --- any thread ----------------------------------------------------------------------

    @property
    def started(self) -> bool:
        return self.stream is not None and self.clock.grid is not None

    def call_back(self) -> None:
        """Call the compiled loop back to Python (any thread).

        The flag is raised before the caller reads the clock, and the lock (a full memory
        barrier) keeps that order; the loop reads the clock before the flag. So a change
        read at clock time T finds the loop either back in Python or having produced only
        samples due before T.
        """
        if self._loop is not None:
            self._loop.call()
            with self._fence_lock:
                pass

    def due(self, now_ns: int) -> int:
        """Stream index of the first sample after clock time ``now_ns`` (0 before the start);
        call ``call_back`` before reading the clock.
        """
        grid = self.clock.grid
        return 0 if grid is None else grid.due(now_ns)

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

    def progress(self) -> tuple[int, int, int]:
        """Messages and samples produced so far, and the messages of the compiled loop (a
        running loop's included).
        """
        c = self.counters
        with self._count_lock:
            done = int(self._loop.io[loop.MESSAGES]) if self._in_loop else 0
            return c.messages + done, c.samples + done * self.n, c.loop_messages + done

    def lag(self, now_ns: int) -> float:
        """Clock now - (stream start + t of the last published sample), s (0 if not started);
        before the first message, from the stream start (t = 0). Differences in integer ns:
        no rounding of the clock's epoch seconds.
        """
        if not self.started:
            return 0.0
        return max(0.0, (now_ns - self.clock.grid.start_ns) * 1e-9 - self.last_t)

    # --- production thread ---------------------------------------------------------------

    def reset(self) -> None:
        """Forget the stream: the next reading starts a new one (``start``)."""
        self.clock.grid = None
        self.stream = None

    def step(self, now: int, sim_active: bool, stop: threading.Event) -> float:
        """Produce what is due at clock reading ``now`` (ns; sim time if ``sim_active``), then,
        on system time with nothing to change, let the compiled loop go on; seconds until the
        next message is due.
        """
        wait = self._step(now, sim_active, stop)
        if wait > 0 and not sim_active and self._loop_ready(stop):
            self._run_loop()  # sleeps, produces and publishes until told otherwise
            return 0.0
        return wait

    def _step(self, now: int, sim_active: bool, stop: threading.Event) -> float:
        self._reading = now
        read_at = time.perf_counter()
        decision = self.clock.observe(now, sim_active, self._next)
        if decision.action == 'wait':
            self.waiting = True
            return MAX_SLEEP_S
        self.waiting = False
        if decision.action in ('start', 'restart'):
            if decision.reason:
                self._warn(decision.reason, f'{decision.reason}: restarting the stream (t '
                           'from 0 again)')
            self._new_stream(0)
            self._log.info(f'stream started at clock t={clock_text(now)} s')
        elif decision.action == 'skip':
            self._warn(decision.reason, f'{decision.reason}: skipping {decision.skipped} samples, '
                       f'resuming at t={decision.skip_to / self.sample_rate:.6f} s (a gap in t)')
            self.counters.skipped_window += decision.skipped
            self._new_stream(decision.skip_to)
        due = decision.due if decision.action == 'run' else self.clock.grid.due(now)
        while self._next + self.n <= due and not stop.is_set():
            if not self._produce_message():
                return MAX_SLEEP_S
        # until the last sample of the next message is due: from the reading above, less the
        # time spent since (one clock reading per wake-up)
        next_due = self.clock.grid.time_ns(self._next + self.n - 1)
        wait = (next_due - now) * 1e-9 - (time.perf_counter() - read_at)
        return min(MAX_SLEEP_S, max(0.0, wait))

    def _warn(self, reason: str, text: str) -> None:
        """A clock warning, throttled per kind of ``reason`` (its text without the figures)."""
        self._clock_warnings.warn(kind_of(reason), text)

    def _new_stream(self, first: int) -> None:
        """A stream whose sample 0 is stream index ``first``: from t = 0 with the shaft at
        angle 0, or (skipping ahead) where the shaft has turned to at the speed in force.
        """
        for event in self.schedule.reset(first):
            self.model = event[3]
        angle = 0.0
        if first and self.stream is not None:
            turned = self.schedule.inputs['speed'] * (first - self._next + 1) / self.sample_rate
            angle = math.fmod(self.stream.angle + turned, 2.0 * math.pi)
        self.stream = self._stream(angle)
        self._offset = self._next = first
        self._resume = None
        self._last_t = math.nan
        self.processor.restart(first)

    def _held(self, count: int) -> None:
        if count:
            self.counters.hold(count)
            self._log.error('solver gave a non-finite pressure for an existing cell: holding '
                            'the last finite value', throttle_duration_sec=1.0)

    def _produce_message(self) -> bool:
        """Produce and publish the next N samples; False if the solver failed."""
        stream, start, n = self.stream, self._next, self.n
        end = start + n
        self.schedule.commit(end)
        if self._resume is None:
            direct = self.processor.passes_through(start, n)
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
                for event in self.schedule.take(k):
                    stream.set_model(event[3])
                stop = max(k + 1, self.schedule.next_index(end))
                self._advance(stream, stop - k, rows, volume, k - start, k)
                k = stop
        except Exception as exc:  # noqa: BLE001 - keep streaming, report in diagnostics
            self.counters.solver_failed(f'{type(exc).__name__}: {exc}')
            self._log.error(f'solver failed at sample {k}: {self.counters.solver_error}',
                            throttle_duration_sec=1.0)
            self._resume, self._resume_direct = k, direct  # go on from k, into the same rows
            return False
        finally:
            self.counters.compute_s += time.perf_counter() - t0
        self._next, self._resume = end, None
        self.counters.samples += n
        self._held(hold_nonfinite(rows, volume, self._last_good,
                                  self.schedule.inputs['inlet_pressure']))
        self._last_t = float(rows[-1, 0])
        if direct:
            self.pressure.publish()
            self.volume.publish()
        else:
            for p_rows, v_rows in self.processor.process(rows, start, volume):
                self.pressure.publish(p_rows)
                self.volume.publish(v_rows)
        if self.delivery is not None:
            self.delivery.publish()
        self.counters.messages += 1
        return True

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
        try:
            publish = rcl_publish_address()
        except (OSError, RuntimeError, AttributeError) as exc:
            self._log.warning(f'compiled_loop: rcl_publish_serialized_message not found '
                              f'({exc}); publishing from Python')
            return None
        # late by up to half the backlog, the loop catches up itself (as Python would);
        # beyond, Python's skip rule decides
        state = loop.LoopState(0, *exact, self.n, round(MAX_BACKLOG_S / 2 * 1e9),
                               max(1, round(LOOP_S / self.message_period)),
                               round(MAX_SLEEP_S * 1e9), publish)
        published = [self.pressure, self.volume] + \
            ([] if self.delivery is None else [self.delivery])
        self._loop_messages = loop.Messages.of(
            [m.publisher.handle.pointer for m in published],
            [m.serialized.ctypes.data for m in published],
            self.pressure.rows, self.volume.rows, self._delivery_rows)
        hand = scratch.hand_over(self.n, *self._inputs())
        if not jit.is_cached([loop.publish_loop]):
            self._log.info('compiling the publishing loop (once per version of the source, a '
                           'few seconds; `igp-sim precompile` does it ahead)')
        state.call()  # returns at once: compiles and publishes nothing
        state.run(hand, self._loop_messages, np.full(2, math.nan), 0.0)
        return state

    def _loop_ready(self, stop: threading.Event) -> bool:
        """Whether the compiled loop may take the stream over for its next run: system
        time, no change queued or restart asked for, a processor that passes the run's
        messages through or needs only its transducer, the inputs in force (then
        ``_loop_args`` is the stream's hand-over).
        """
        state, stream = self._loop, self.stream
        if (state is None or stream is None or self._resume is not None or
                stop.is_set() or self.clock.restart_requested):
            return False
        state.ctrl[loop.ATTENTION] = 0  # a change from now on calls the loop back
        with self._fence_lock:
            pass
        end = self._next + self.n * int(state.grid[loop.MAX_MESSAGES])
        if self.schedule.next_index(end) < end or self.clock.restart_requested:
            return False
        if self.processor.passes_through(self._next, end - self._next):
            sensor = None
        else:
            sensor = self.processor.loop_sensor(self._next, end - self._next)
            if sensor is None:
                return False
        hand = stream.hand_over(self.n, *self._inputs())
        if hand is None:
            return False
        self._loop_args = hand
        self._loop_sensor = sensor
        return True

    def _run_loop(self) -> None:
        """Run the compiled loop from the next message until it returns, and account for
        what it did as ``_produce_message`` would have.
        """
        state, stream, n, c = self._loop, self.stream, self.n, self.counters
        io = state.io
        io[:] = 0
        io[loop.NEXT] = self._next
        io[loop.FIRST] = first = stream.samples_produced
        io[loop.LAST_NOW] = self._reading  # (the loop returns on any reading before it)
        state.grid[loop.START_NS] = self.clock.grid.start_ns
        code = loop.LIMIT
        with self._count_lock:
            self._in_loop = True
        try:
            # (holding the handles: the publishers cannot be destroyed under the loop)
            with contextlib.ExitStack() as handles:
                for message in (self.pressure, self.volume, self.delivery):
                    if message is not None:
                        handles.enter_context(message.publisher.handle)
                code = state.run(self._loop_args, self._loop_messages, self._last_good,
                                 self.schedule.inputs['inlet_pressure'], self._loop_sensor)
        finally:
            with self._count_lock:
                short = code == loop.SLOTS and io[loop.LAST_COUNT] < n
                last = (int(io[loop.LAST_COUNT]), n) if short else (0, 0)
                stream.take_back(int(io[loop.FIRST]) - first, *last)
                messages = int(io[loop.MESSAGES])
                c.messages += messages
                c.loop_messages += messages
                c.samples += messages * n
                self._next = int(io[loop.NEXT])
                if messages:
                    self._last_t = float(self.pressure.rows[-1, 0])
                if short:  # the message goes on in Python, in the same buffers
                    self._resume, self._resume_direct = self._next + last[0], True
                c.compute_s += int(io[loop.COMPUTE_NS]) * 1e-9
                self.clock.last_now_ns = max(self.clock.last_now_ns, int(io[loop.LAST_NOW]))
                self._in_loop = False
        self.schedule.commit(self._next + (n if short else 0))
        self._held(int(io[loop.HELD]))
        if code == loop.PUBLISH_FAILED:
            self._log.error(f'publishing failed (rcl return code {int(io[loop.PUBLISH_RC])})',
                            throttle_duration_sec=1.0)
