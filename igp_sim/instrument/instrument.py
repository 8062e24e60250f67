"""The bench instrument: two transducers (p1, p2) and the fault list over a stream's samples.

Pure numpy, no ROS; the node calls ``Instrument.process`` on each chunk of ideal pressures
before publishing and ``Instrument.message_fate`` on each message. Samples are addressed by
their index k in the stream (``t = k / sample_rate``), so the output for a given seed, inputs
and fault list does not depend on how the samples are grouped into chunks or messages.
"""

from __future__ import annotations

import collections
import math
import threading
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from igp_sim.instrument.activity import Activity, first_index, whole
from igp_sim.instrument.fault_events import EdgeTracker, FaultEvent
from igp_sim.instrument.faults import (
    ADDITIVE_KINDS,
    CLOCK_KINDS,
    MESSAGE_KINDS,
    REPLACING_KINDS,
    SENSITIVITY_KINDS,
    Fault,
    check_names,
)
from igp_sim.instrument.noise import standard_normal, uniform
from igp_sim.instrument.transducer import Transducer, TransducerSettings
from igp_sim.parameters import ParameterError

__all__ = ['Instrument', 'warm_up', 'MAX_EVENTS']

#: Events kept between two ``take_events`` calls (older ones are dropped and counted).
MAX_EVENTS = 10_000

_IDEAL = TransducerSettings()


class Instrument:
    """Transducer model and fault injection for the channels p1, p2 of one stream.

    ``teeth``: the pinion's teeth, for faults triggered by a mesh-cycle count. Thread-safe:
    ``process`` and ``message_fate`` run on one thread (the stream's), the rest on any.
    """

    def __init__(self, settings: TransducerSettings, sample_rate: float,
                 faults: Sequence[Fault] = (), teeth: int | None = None) -> None:
        self.sample_rate = float(sample_rate)
        self.teeth = teeth
        self._lock = threading.RLock()
        self._transducer = Transducer(settings, sample_rate)
        self._settings = settings
        self._events: collections.deque[FaultEvent] = collections.deque(maxlen=MAX_EVENTS)
        self.events_lost = 0  #: events dropped because ``take_events`` was not called
        self._acts: tuple[_Run, ...] = ()
        self._seen: set[str] = set()  # labels of faults that acted since take_seen
        self.faults = faults
        #: changes set at run time: (sample index, settings or None, faults or None)
        self._pending: list[tuple[int, TransducerSettings | None, tuple[Fault, ...] | None]] = []

    def schedule(self, index: int, settings: TransducerSettings | None = None,
                 faults: Sequence[Fault] | None = None) -> None:
        """Apply new settings and/or a new fault list from sample ``index`` on (any thread);
        ``process`` splits its chunk there, so a change lands on an exact sample.
        """
        with self._lock:
            self._pending.append((index, settings, None if faults is None else tuple(faults)))
            self._pending.sort(key=lambda change: change[0])

    def _apply_due(self, index: int) -> int | None:
        """Apply the changes due at or before ``index``; the index of the next, or None."""
        with self._lock:
            while self._pending and self._pending[0][0] <= index:
                _, settings, faults = self._pending.pop(0)
                if settings is not None:
                    self.settings = settings
                if faults is not None:
                    self.faults = faults
            return self._pending[0][0] if self._pending else None

    @property
    def settings(self) -> TransducerSettings:
        """The transducer settings in force (both channels)."""
        return self._settings

    @settings.setter
    def settings(self, settings: TransducerSettings) -> None:
        with self._lock:
            self._settings = settings
            self._transducer.settings = settings  # new bandwidth or damping: at rest again
            for run in self._acts:
                run.activity.reseed(settings.seed)

    # --- the fault list -------------------------------------------------------------------

    @property
    def faults(self) -> tuple[Fault, ...]:
        """The fault list in force; setting it replaces the whole list (``()`` clears): the
        faults acting end at the last sample they acted on.
        """
        return tuple(run.fault for run in self._acts)

    @faults.setter
    def faults(self, faults: Sequence[Fault]) -> None:
        faults = tuple(faults)
        check_names(faults)
        with self._lock:
            for run in self._acts:
                run.tracker.close()
            self._acts = tuple(self._run(f) for f in faults)
            self._held: dict[tuple[str, int], float] = {}  # (name, channel) -> held reading

    def _run(self, fault: Fault) -> _Run:
        if fault.trigger == 'mesh' and self.teeth is None:
            raise ParameterError(f'parameter faults: entry {fault.index} ({fault.name}): '
                                 f'field \'trigger\': invalid value \'mesh\'; valid: p1, p2, '
                                 f'angle, external (this instrument is not given the pinion\'s '
                                 f'teeth, so it counts no mesh cycles)')
        activity = Activity(fault, self.sample_rate, self._settings.seed, self.teeth)

        def emit(edge: str, index: int) -> None:
            if len(self._events) == MAX_EVENTS:
                self.events_lost += 1  # (the oldest goes)
            self._events.append(FaultEvent(fault.name, fault.kind, fault.channel, edge, index,
                                           index / self.sample_rate))

        return _Run(fault, activity, EdgeTracker(emit))

    def add_fault(self, fault: Fault) -> None:
        """Arm one more fault (any thread): it acts from its ``start`` (or trigger) on, on
        the samples processed from now. ``ParameterError`` if its name is taken.
        """
        with self._lock:
            check_names([fault], (run.fault.name for run in self._acts))
            self._acts = self._acts + (self._run(fault),)

    def clear_fault(self, name: str) -> bool:
        """Remove the fault ``name`` (any thread; it ends at the last sample it acted on);
        False if there is none of that name.
        """
        with self._lock:
            for run in self._acts:
                if run.fault.name == name:
                    run.tracker.close()
                    self._acts = tuple(r for r in self._acts if r is not run)
                    return True
            return False

    def trigger(self, name: str) -> bool:
        """Fire the external trigger of the fault ``name`` (any thread): it starts at the
        first sample of the next chunk processed (not before its ``start``). False if there is
        no such fault, its trigger is not ``external``, or it has fired already.
        """
        with self._lock:
            return any(run.fault.name == name and run.activity.trigger() for run in self._acts)

    def fault_states(self) -> dict[str, list[str]]:
        """The names of the faults listed, by state: ``armed`` (its window or trigger not
        reached yet), ``in_force`` (its window begun, not over: an intermittent fault's
        off-times included), ``finished`` (its window over), each in list order.
        """
        states: dict[str, list[str]] = {'armed': [], 'in_force': [], 'finished': []}
        with self._lock:
            for run in self._acts:
                a = run.activity
                state = 'finished' if a.finished else 'in_force' if a.started else 'armed'
                states[state].append(run.fault.name)
        return states

    def take_events(self) -> list[FaultEvent]:
        """The start and end events since the last call, in the order they happened
        (``fault_events``); at most ``MAX_EVENTS`` are kept between calls.
        """
        with self._lock:
            events = list(self._events)
            self._events.clear()
        return events

    def reset(self) -> None:
        """A power cycle: pending changes apply now, filters at rest, stuck faults forget
        their held readings.
        """
        self._apply_due(2**62)
        self._transducer.reset()
        self._held = {}

    @property
    def ideal(self) -> bool:
        """True when the output equals the input: ideal settings and no faults."""
        return self._settings == _IDEAL and not self._acts

    def passes_through(self, end: int) -> bool:
        """True when the samples before ``end`` (those not yet processed) come out as they go
        in: the instrument is ideal and no change is scheduled before ``end``.
        """
        with self._lock:
            if self._pending and self._pending[0][0] < end:
                return False
        return self.ideal

    def loop_sensor(self, first: int, end: int
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """The transducer's ``(coefficients, state, key)`` when the samples ``first ..
        end - 1`` need nothing else: no change is scheduled before ``end`` and no fault can
        act on them or has a trigger to watch there (``sensor_kernel.sense`` on them, on that
        state, then gives what ``process`` would); else None.
        """
        with self._lock:
            if self._pending and self._pending[0][0] < end:
                return None
            if any(run.tracker.on or run.activity.may_act(first, end) for run in self._acts):
                return None
        t = self._transducer
        return t.coefficients, t.state, t.key

    def times(self, first: int, n: int) -> np.ndarray:
        """Stream times of samples ``first .. first + n - 1``, s (k / sample_rate exactly)."""
        return np.arange(first, first + n) / self.sample_rate

    # --- the samples ------------------------------------------------------------------------

    def process(self, first: int, pressures: np.ndarray, clock: np.ndarray | None = None
                ) -> np.ndarray:
        """The readings for the ideal ``pressures`` (n x 2: p1, p2, Pa gauge) of samples
        ``first ..``; a new array, NaN where a cell does not exist or a ``nan`` fault acts.
        ``clock`` (n x 2: t, angle), if given, feeds the angle and mesh triggers and is
        changed in place where a ``freeze`` fault acts.
        """
        ideal = np.asarray(pressures, dtype=np.float64)
        n = len(ideal)
        change = self._apply_due(first)
        if change is not None and change < first + n:  # split at the change
            cut = change - first
            head = None if clock is None else clock[:cut]
            tail = None if clock is None else clock[cut:]
            return np.concatenate([self._process(first, ideal[:cut], head),
                                   self.process(change, ideal[cut:], tail)])
        return self._process(first, ideal, clock)

    def _process(self, first: int, ideal: np.ndarray, clock: np.ndarray | None) -> np.ndarray:
        if self.ideal:
            return ideal.copy()
        with self._lock:
            return self._process_locked(first, ideal, clock)

    def _process_locked(self, first: int, ideal: np.ndarray, clock: np.ndarray | None
                        ) -> np.ndarray:
        n = len(ideal)
        end = first + n
        angle = None if clock is None else clock[:, 1].copy()
        acting: list[tuple[_Run, np.ndarray | slice, bool]] = []
        for run in self._acts:
            if not (run.tracker.on or run.activity.may_act(first, end)):
                continue
            mask = run.activity.mask(first, n, ideal, angle)
            if run.fault.kind in MESSAGE_KINDS:
                continue  # (their events come with the message's fate)
            was_on = run.tracker.on and run.tracker.last_on == first - 1
            run.tracker.feed(first, mask, not run.activity.on_at(end))
            if mask is whole(n) or mask.all():  # (a view of a chunk it acts on whole)
                acting.append((run, slice(None), was_on))
            elif mask.any():
                acting.append((run, mask, was_on))
            else:
                continue
            self._seen.add(run.fault.label)
        timed = any(run.fault.ramp or run.fault.kind in ('drift', 'noise_drift')
                    for run, _, _ in acting)
        t = self.times(first, n) if timed else None  # (only where a fault reads it)
        out = self._transducer.respond(ideal)
        seed = self._settings.seed
        for run, mask, _ in acting:
            kind = run.fault.kind
            if kind in SENSITIVITY_KINDS:
                for c in run.fault.channels:
                    self._sensitivity(run, mask, out[:, c], t, c)
        for run, mask, _ in acting:
            if run.fault.kind in ADDITIVE_KINDS:
                for c in run.fault.channels:
                    self._add(run, mask, out[:, c], t, seed, c, first)
        self._transducer.add_noise(out, first)
        self._transducer.digitise(out)
        for run, mask, was_on in acting:
            fault = run.fault
            if fault.kind in REPLACING_KINDS:
                for c in fault.channels:
                    self._replace(run, mask, was_on, out[:, c], c)
            elif fault.kind in CLOCK_KINDS and clock is not None:
                for c in fault.channels:
                    self._hold(run, mask, was_on, clock[:, c], c)
        return out

    def _ramp(self, run: _Run, t: np.ndarray | None, mask: np.ndarray | slice
              ) -> np.ndarray | float:
        """The fraction of the fault's value reached at the times ``t[mask]`` (1 without a
        ramp).
        """
        ramp = run.fault.ramp
        return 1.0 if ramp == 0.0 else np.clip((t[mask] - self._since(run)) / ramp, 0.0, 1.0)

    def _since(self, run: _Run) -> float:
        """The time the fault's window began, s: its start, or the sample its trigger
        fired on.
        """
        a = run.activity
        return run.fault.start if not run.fault.trigger else a.k0 / self.sample_rate

    def _sensitivity(self, run: _Run, mask: np.ndarray | slice, y: np.ndarray,
                     t: np.ndarray | None, channel: int) -> None:
        """``gain_step``: the sensitivity times ``value`` (the zero offset stays)."""
        factor = 1.0 + (run.fault.value - 1.0) * self._ramp(run, t, mask)
        offset = self._settings.channel(channel).offset
        y[mask] = (y[mask] - offset) * factor + offset

    def _add(self, run: _Run, mask: np.ndarray | slice, y: np.ndarray, t: np.ndarray | None,
             seed: int, channel: int, first: int) -> None:
        """Apply an additive or multiplicative fault to ``y`` in place where ``mask``."""
        fault = run.fault
        kind, value = fault.kind, fault.value
        if kind == 'offset':
            y[mask] += value * self._ramp(run, t, mask)
        elif kind == 'gain':
            y[mask] *= 1.0 + (value - 1.0) * self._ramp(run, t, mask)
        elif kind == 'drift':
            tau = t[mask] - self._since(run)
            if fault.ramp == 0.0:
                y[mask] += value * tau
            else:  # the rate reached over the ramp: its integral
                r = fault.ramp
                y[mask] += value * np.where(tau < r, tau * tau / (2.0 * r), tau - r / 2.0)
        elif kind in ('noise', 'noise_drift'):
            code = 1 if kind == 'noise' else 5
            draws = standard_normal(seed, run.activity.stream(code, channel), first,
                                    len(y))
            scale = (value * self._ramp(run, t, mask) if kind == 'noise' else
                     value * (t[mask] - self._since(run)))
            y[mask] += scale * draws[mask]
        elif kind == 'spike':
            draws = uniform(seed, run.activity.stream(2, channel), first, len(y))
            hits = draws < fault.rate / self.sample_rate
            if isinstance(mask, np.ndarray):
                hits &= mask
            y[hits] += value

    def _replace(self, run: _Run, mask: np.ndarray | slice, was_on: bool, y: np.ndarray,
                 channel: int) -> None:
        """Apply a fault that replaces the reading to ``y`` in place where ``mask``."""
        fault, s = run.fault, self._settings.channel(channel)
        if fault.kind == 'stuck':
            self._hold(run, mask, was_on, y, channel)
        elif fault.kind == 'saturate':
            y[mask] = s.range_min if fault.value < 0 else s.range_max
        elif fault.kind == 'nan':
            y[mask] = math.nan
        elif fault.kind == 'wire_break':
            y[mask] = s.range_min if math.isnan(fault.value) else fault.value

    def _hold(self, run: _Run, mask: np.ndarray | slice, was_on: bool, y: np.ndarray,
              channel: int) -> None:
        """Hold ``y`` at its value on the first sample of each run of ``mask`` (a run going
        on from the last chunk keeps the value it held).
        """
        key = (run.fault.name, channel)
        if isinstance(mask, slice):  # the whole chunk: one run
            if not (was_on and key in self._held):
                self._held[key] = float(y[0])
            y[:] = self._held[key]
            return
        d = np.diff(mask.astype(np.int8), prepend=np.int8(0), append=np.int8(0))
        for a, b in zip(np.flatnonzero(d > 0), np.flatnonzero(d < 0), strict=True):
            if not (a == 0 and was_on and key in self._held):
                self._held[key] = float(y[a])
            y[a:b] = self._held[key]

    # --- whole messages -----------------------------------------------------------------------

    def message_fate(self, first: int, n: int) -> tuple[bool, float]:
        """``(dropped, delay_s)`` of the message of samples ``first .. first + n - 1``: dropped
        if a ``dropout`` acts on any of its samples; delayed by the largest ``delay`` acting
        on its last sample.
        """
        dropped, delay = False, 0.0
        with self._lock:
            for run in self._acts:
                fault = run.fault
                if fault.kind not in MESSAGE_KINDS:
                    continue
                if not (run.tracker.on or run.activity.may_act(first, first + n)):
                    continue
                mask = run.activity.mask(first, n)
                acted = bool(mask.any() if fault.kind == 'dropout' else mask[-1])
                run.tracker.feed(first, np.full(n, acted), run.activity.finished)
                if not acted:
                    continue
                if fault.kind == 'dropout':
                    dropped = True
                else:
                    delay = max(delay, fault.value)
                self._seen.add(fault.label)
        return dropped, delay

    def take_seen(self) -> list[str]:
        """Labels of the faults that acted on a sample or message since the last call, sorted
        (a fault shorter than the diagnostics period is reported though it is over by then).
        """
        with self._lock:
            seen, self._seen = self._seen, set()
        return sorted(seen)

    def active(self, t: float) -> list[str]:
        """Labels (``kind:channel``) of the faults in force at stream time ``t``, sorted: those
        acting on its sample (as far as known, for a sample not processed yet).
        """
        k = first_index(t, self.sample_rate)
        with self._lock:
            return sorted({run.fault.label for run in self._acts if run.activity.on_at(k)})


class _Run(NamedTuple):
    """A listed fault, when it acts and the edges of its runs."""

    fault: Fault
    activity: Activity
    tracker: EdgeTracker


def warm_up() -> None:
    """Compile the transducer's kernels now (or load them from the cache: milliseconds), so
    that the first message with a real transducer does not wait for the compiler.
    """
    settings = TransducerSettings(bandwidth=1000.0, noise=1.0, resolution=1.0)
    Instrument(settings, 20_000.0).process(0, np.ones((4, 4))[:, 2:4])
