"""The time bookkeeping of pump_node, without ROS: the sample grid, clock jumps, input events.

- ``SampleGrid``: sample k of a stream started at clock time ``start_ns`` lies at
  ``start_ns + k / sample_rate`` (exact integer arithmetic in ns); which samples are due at a
  clock reading, and when the next one falls due.
- ``StreamClock``: what to do at a clock reading: wait for ``/clock``, start, restart (the clock
  jumped back, or switched between system and sim time), skip ahead (the clock leapt forward
  beyond ``max_backlog_s``, or the producer fell that far behind), or produce the samples
  that are due.
- ``InputSchedule``: inputs and model changes stamped with the index of the first sample after
  their arrival, shared between the thread that receives them and the one that produces.
"""

from __future__ import annotations

import collections
import dataclasses
import threading
from fractions import Fraction
from typing import Any

NS = 10**9


class SampleGrid:
    """Sample k at clock time ``start_ns + k / sample_rate`` (ns, exact rational arithmetic)."""

    def __init__(self, sample_rate: float, start_ns: int) -> None:
        num, den = Fraction(sample_rate).as_integer_ratio()
        self._num, self._den = num, den * NS  # samples per ns = num / den, exact
        self.start_ns = start_ns

    def due(self, now_ns: int) -> int:
        """Number of samples at or before ``now_ns`` (index of the first one not yet due)."""
        if now_ns < self.start_ns:
            return 0
        return (now_ns - self.start_ns) * self._num // self._den + 1

    def time_ns(self, k: int) -> int:
        """The first clock reading (ns) at which sample k is due."""
        return self.start_ns + -(-k * self._den // self._num)


@dataclasses.dataclass
class Decision:
    """What the producer does at a clock reading.

    ``action``: ``wait`` (sim time active and no ``/clock`` yet), ``start`` / ``restart`` (a new
    stream at ``grid.start_ns``, t from 0; ``reason`` says why), ``skip`` (resume at sample
    ``skip_to``, on the same grid, ``skipped`` samples never produced), or ``run``; ``due``:
    samples due at this reading.
    """

    action: str
    due: int = 0
    reason: str = ''
    skip_to: int = 0
    skipped: int = 0


class StreamClock:
    """Turn clock readings into start, restart, skip-ahead and due-sample decisions.

    A backward jump by more than ``tolerance_ns`` restarts the stream (t from 0 again); a
    switch between system and sim time (``use_sim_time`` set at run time) restarts it at the
    new clock's time; a backlog of more than ``max_backlog_s`` of samples to produce skips
    ahead (logged as a leap of the clock when the clock itself moved that far since the last
    reading, else as the producer falling behind) to the message of ``samples_per_message``
    samples that holds the current time, on the same grid (a gap in t), instead of producing
    every skipped sample.
    """

    def __init__(self, sample_rate: float, samples_per_message: int, tolerance_ns: int,
                 max_backlog_s: float) -> None:
        self.sample_rate = sample_rate
        self.n = samples_per_message
        self.tolerance_ns = tolerance_ns
        self.max_backlog = max(2 * samples_per_message, round(max_backlog_s * sample_rate))
        self.grid: SampleGrid | None = None
        self.last_now_ns = 0
        self.sim_active = False
        self.restart_requested = ''
        #: counters: restarts after a backward jump, clock-source switches, forward skips
        #: (of them, after the producer fell behind a clock that moved on as usual), samples
        #: skipped in all
        self.jumps_back = 0
        self.source_changes = 0
        self.skips = 0
        self.falls_behind = 0
        self.samples_skipped = 0

    def observe(self, now_ns: int, sim_active: bool, next_index: int) -> Decision:
        """The decision at clock reading ``now_ns`` when ``next_index`` is the next sample to
        produce (``sim_active``: the clock is sim time from ``/clock``).
        """
        if sim_active and now_ns == 0:
            return Decision('wait')
        if self.grid is None:
            self.restart_requested = ''  # a first start is a fresh stream anyway
            return self._start('start', now_ns, sim_active, '')
        if self.restart_requested:
            reason, self.restart_requested = self.restart_requested, ''
            return self._start('restart', now_ns, sim_active, reason)
        if sim_active != self.sim_active:
            self.source_changes += 1
            source = 'sim time (/clock)' if sim_active else 'system time'
            return self._start('restart', now_ns, sim_active,
                               f'the clock switched to {source}')
        if now_ns < self.last_now_ns - self.tolerance_ns:
            self.jumps_back += 1
            return self._start('restart', now_ns, sim_active,
                               f'the clock jumped back by '
                               f'{(self.last_now_ns - now_ns) / NS:.6f} s')
        advance_ns = now_ns - self.last_now_ns
        self.last_now_ns = max(self.last_now_ns, now_ns)
        due = self.grid.due(now_ns)
        if due - next_index > self.max_backlog:
            skip_to = max(next_index, due // self.n * self.n)
            skipped = skip_to - next_index
            self.skips += 1
            self.samples_skipped += skipped
            if advance_ns * self.sample_rate > self.max_backlog * NS:
                reason = f'the clock leapt ahead by {skipped / self.sample_rate:.6f} s'
            else:  # the clock moved on as usual: the producer could not keep up with it
                self.falls_behind += 1
                reason = (f'the stream fell {(due - next_index) / self.sample_rate:.6f} s '
                          f'behind the clock (producing slower than real time)')
            return Decision('skip', due=due, skip_to=skip_to, skipped=skipped, reason=reason)
        return Decision('run', due=due)

    def _start(self, action: str, now_ns: int, sim_active: bool, reason: str) -> Decision:
        self.grid = SampleGrid(self.sample_rate, now_ns)
        self.last_now_ns = now_ns
        self.sim_active = sim_active
        return Decision(action, due=1, reason=reason)


#: An input event: (first sample index it applies to, kind, name, value); kind ``input`` (a
#: speed or port pressure) or ``model`` (a built model, applied from the next cell birth).
Event = tuple[int, str, str, Any]


class InputSchedule:
    """Inputs in force and the changes waiting for their sample index; thread-safe.

    The receiving thread calls ``add`` with the number of samples due at the arrival; the
    producer ``commit``s the samples it is about to produce before taking their events, so an
    event never lands inside samples already committed.
    """

    def __init__(self, inputs: dict[str, float]) -> None:
        self.inputs = dict(inputs)
        self._events: collections.deque[Event] = collections.deque()
        self._committed = 0
        self._lock = threading.Lock()

    def add(self, due: int, kind: str, name: str, value: Any) -> int:
        """Queue a change from sample ``max(due, committed, last queued)``; that index."""
        with self._lock:
            index = max(due, self._committed)
            if self._events:
                index = max(index, self._events[-1][0])
            self._events.append((index, kind, name, value))
            return index

    def latest(self, name: str) -> float:
        """The last accepted value of input ``name`` (it may not be in force yet)."""
        with self._lock:
            for _, kind, event_name, value in reversed(self._events):
                if kind == 'input' and event_name == name:
                    return value
            return self.inputs[name]

    def commit(self, end: int) -> None:
        """The producer will produce samples below ``end``: later events come after them."""
        with self._lock:
            self._committed = max(self._committed, end)

    def take(self, k: int) -> list[Event]:
        """Pop the events due at or before sample ``k``; inputs are updated, models returned."""
        models = []
        with self._lock:
            while self._events and self._events[0][0] <= k:
                event = self._events.popleft()
                if event[1] == 'input':
                    self.inputs[event[2]] = event[3]
                else:
                    models.append(event)
        return models

    def next_index(self, end: int) -> int:
        """The index of the next queued event, or ``end`` if none comes before it."""
        with self._lock:
            return min(end, self._events[0][0]) if self._events else end

    def reset(self, first: int) -> list[Event]:
        """A new stream from sample ``first``: every queued event applies now (inputs
        updated, models returned in order).
        """
        with self._lock:
            models = []
            while self._events:
                event = self._events.popleft()
                if event[1] == 'input':
                    self.inputs[event[2]] = event[3]
                else:
                    models.append(event)
            self._committed = first
            return models
