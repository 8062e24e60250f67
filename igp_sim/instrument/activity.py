"""When one fault acts: its window, its trigger and its on/off pattern over the stream's sample
indices. No ROS.

``Activity.mask(first, n, ...)`` says which of the samples ``first .. first + n - 1`` the
fault acts on, advancing what it has to remember (the sample its trigger fired on, the random
burst in progress) as the samples come in order; a sample asked for again gets the same
answer (the runs acted on are kept), so a message's fate (``Instrument.message_fate``) reads
what ``Instrument.process`` decided. The semantics, in sample indices k (t = k / fs):

- window: from ``k0``, the first sample at or after ``start`` (a trigger: the sample it fires
  on), to ``k1`` exclusive, the first sample at or after ``start + duration`` (a trigger:
  ``k0`` plus the samples of ``duration``, ceil(duration fs));
- trigger ``p1``/``p2``: the first sample from ``start`` on whose ideal (true) pressure on
  that channel is above ``above`` (or below ``below``); ``angle``: whose drive angle (rad, in
  [0, 2 pi)) is; ``mesh``: after which more than ``above`` mesh cycles (drive angle turned
  since the trigger was armed, times the pinion's teeth / 2 pi) have passed; ``external``: the
  first sample of the first chunk processed after ``Instrument.trigger`` (not before
  ``start``). A trigger fires once;
- ``period``/``duty``: within the window, on at the samples with
  ``(k - k0) mod (period fs) < duty period fs``;
- ``rate``/``length`` (random bursts): within the window, while off a burst starts at sample
  k when the uniform deviate ``u1(k) < rate / fs``; it lasts ``1 + floor(ln u2(k) /
  ln(1 - 1 / m))`` samples (geometric, mean ``m = length fs``; 1 if m <= 1), then at least one
  sample is off. ``u1``, ``u2``: counter-based deviates of (sensor_seed, the fault's name,
  the sample index), so the bursts do not depend on how samples are grouped.
"""

from __future__ import annotations

import collections
import functools
import hashlib
import math

import numpy as np

from igp_sim.instrument.faults import Fault
from igp_sim.instrument.noise import stream_id, uniform

__all__ = ['Activity', 'first_index', 'name_id', 'whole']

#: On-runs remembered per fault (for a message's fate and ``active``); older ones are dropped.
KEPT_RUNS = 256
_TWO_PI = 2.0 * math.pi


def first_index(t: float, sample_rate: float) -> float:
    """The first sample index k with k / sample_rate >= t (t within 1e-9 of a sample counts
    as on it, so that start + duration lands on the grid); inf stays inf.
    """
    if math.isinf(t):
        return t
    return math.ceil(t * sample_rate - 1e-9)


@functools.lru_cache(maxsize=16)
def whole(n: int) -> np.ndarray:
    """A read-only mask of ``n`` samples all acted on (``mask`` of a chunk inside a steady
    fault's window: no array made per message).
    """
    out = np.ones(n, dtype=bool)
    out.flags.writeable = False
    return out


def name_id(name: str) -> int:
    """A 64-bit number of a fault's name (its random draws' stream)."""
    return int.from_bytes(hashlib.blake2b(name.encode(), digest_size=8).digest(), 'little')


class Activity:
    """The samples one fault acts on (see the module docstring); ``teeth``: the pinion's
    teeth (mesh cycles per drive revolution), for a ``mesh`` trigger.
    """

    def __init__(self, fault: Fault, sample_rate: float, seed: int,
                 teeth: int | None = None) -> None:
        self.fault = fault
        self.sample_rate = fs = float(sample_rate)
        self.armed_from = first_index(fault.start, fs)
        if fault.trigger:
            self.k0: float | None = None
            self.k1 = math.inf
        else:
            self.k0 = self.armed_from
            self.k1 = first_index(fault.end, fs)
        self._span = first_index(fault.duration, fs)
        self._level = fault.above if fault.above is not None else fault.below
        self._teeth = teeth
        self._pending = False  # an external trigger waits for the next chunk
        self._travel = 0.0  # mesh trigger: drive angle turned since armed, rad
        self._last_angle = math.nan
        self._period = None if fault.period is None else fault.period * fs
        self.key = name_id(fault.name)  #: the stream number of its random draws
        self._streams: dict[tuple[int, int | None], int] = {}
        self._seed = seed
        if fault.length is not None:
            m = fault.length * fs
            self._p = fault.rate / fs
            self._log_q = math.log1p(-1.0 / m) if m > 1.0 else 0.0
        self._on_until = -1  # bursts: end (exclusive) of the last burst
        self._next_start = 0  # bursts: first sample a new burst may start on
        self.runs: collections.deque[list[int]] = collections.deque(maxlen=KEPT_RUNS)
        self.advanced = 0  # samples before this are decided (their runs are in ``runs``)

    def stream(self, code: int, channel: int | None = None) -> int:
        """The stream number of this fault's draws of kind ``code`` (on ``channel``)."""
        key = (code, channel)
        if key not in self._streams:
            parts = (code, self.key) if channel is None else (code, self.key, channel)
            self._streams[key] = stream_id(*parts)
        return self._streams[key]

    def reseed(self, seed: int) -> None:
        """Draw the bursts from ``seed`` from the next sample decided on."""
        self._seed = seed

    # --- what is known ----------------------------------------------------------------

    @property
    def started(self) -> bool:
        """True once the window has begun (a trigger fired)."""
        return self.k0 is not None and self.advanced > self.k0

    @property
    def finished(self) -> bool:
        """True once the window is over (no sample from ``advanced`` on is acted on)."""
        return self.k0 is not None and self.advanced >= self.k1

    def may_act(self, first: int, end: int) -> bool:
        """False when the fault surely acts on none of the samples ``first .. end - 1``."""
        if self.k0 is None:
            if self.fault.trigger == 'external':
                return self._pending
            return end > self.armed_from
        return first < self.k1 and end > self.k0

    def trigger(self) -> bool:
        """An external trigger: fires at the next chunk; False if it cannot (not external,
        already fired).
        """
        if self.fault.trigger != 'external' or self.k0 is not None:
            return False
        self._pending = True
        return True

    def on_at(self, k: int) -> bool:
        """Whether sample ``k`` is (or, ahead of ``advanced``, will be as far as known now)
        acted on.
        """
        if k < self.advanced:
            return any(a <= k < b for a, b in self.runs)
        if self.k0 is None or not self.k0 <= k < self.k1:
            return False
        if self._period is not None:
            return bool(math.fmod(k - self.k0, self._period) < self.fault.duty * self._period)
        if self.fault.length is not None:
            if k < self._on_until:
                return True
            return (k >= self._next_start and k == self.advanced and
                    bool(uniform(self._seed, self.stream(3), k, 1)[0] < self._p))
        return True

    # --- advancing ----------------------------------------------------------------------

    def mask(self, first: int, n: int, ideal: np.ndarray | None = None,
             angle: np.ndarray | None = None) -> np.ndarray:
        """The samples ``first .. first + n - 1`` the fault acts on (bool, n); ``ideal`` (n x 2,
        the true p1, p2) and ``angle`` (n, rad) feed the triggers that watch them.
        """
        out = np.zeros(n, dtype=bool)
        if self.advanced > first:  # decided already: from the runs
            done = min(n, self.advanced - first)
            for a, b in self.runs:
                lo, hi = max(a, first), min(b, first + done)
                if lo < hi:
                    out[lo - first:hi - first] = True
            if done == n:
                return out
            cut = done
            ideal = None if ideal is None else ideal[cut:]
            angle = None if angle is None else angle[cut:]
            out[cut:] = self.mask(first + cut, n - cut, ideal, angle)
            return out
        end = first + n
        if self.k0 is None:
            self._watch(first, n, ideal, angle)
        if self.k0 is not None:
            lo, hi = max(first, self.k0), min(end, self.k1)
            if lo < hi:
                if self._period is not None:
                    j = np.arange(lo - self.k0, hi - self.k0, dtype=np.float64)
                    out[lo - first:hi - first] = (np.fmod(j, self._period) <
                                                  self.fault.duty * self._period)
                elif self.fault.length is not None:
                    self._bursts(lo, hi, out[lo - first:hi - first])
                else:  # one run: recorded as it is
                    self._add_run(lo, hi)
                    self.advanced = max(self.advanced, end)
                    if lo == first and hi == end:
                        return whole(n)
                    out[lo - first:hi - first] = True
                    return out
        self._record(first, out)
        self.advanced = max(self.advanced, end)
        return out

    def _watch(self, first: int, n: int, ideal: np.ndarray | None,
               angle: np.ndarray | None) -> None:
        """Look for the trigger among the samples ``first ..`` (it is armed from
        ``armed_from``); set ``k0``, ``k1`` where it fires.
        """
        f = self.fault
        skip = max(0, min(n, self.armed_from - first))  # not armed yet
        fired: int | None = None
        if f.trigger == 'external':
            if self._pending and skip < n:
                fired = skip
        elif f.trigger in ('p1', 'p2'):
            if ideal is not None:
                x = ideal[skip:, 0 if f.trigger == 'p1' else 1]
                fired = self._first_beyond(x, skip)
        elif angle is not None:
            a = np.asarray(angle[skip:], dtype=np.float64)
            if f.trigger == 'angle':
                fired = self._first_beyond(a, skip)
            elif len(a):
                travel = self._mesh_travel(a)
                fired = self._first_beyond(travel * (self._teeth / _TWO_PI), skip)
        if fired is not None:
            self.k0 = first + fired
            self.k1 = self.k0 + self._span
            self._next_start = self.k0
            self._pending = False

    def _first_beyond(self, x: np.ndarray, offset: int) -> int | None:
        hits = np.flatnonzero(x > self._level if self.fault.above is not None
                              else x < self._level)
        return offset + int(hits[0]) if len(hits) else None

    def _mesh_travel(self, a: np.ndarray) -> np.ndarray:
        """Drive angle turned since armed at each of the angles ``a`` (rad, wrapped to
        [0, 2 pi)); a step between samples is taken as the shorter way round.
        """
        previous = a[0] if math.isnan(self._last_angle) else self._last_angle
        step = np.diff(a, prepend=previous)
        step = np.mod(step + math.pi, _TWO_PI) - math.pi
        travel = self._travel + np.cumsum(step)
        self._travel, self._last_angle = float(travel[-1]), float(a[-1])
        return travel

    def _bursts(self, lo: int, hi: int, out: np.ndarray) -> None:
        """Random bursts on the samples ``lo .. hi - 1`` (all in the window) into ``out``."""
        starts = uniform(self._seed, self.stream(3), lo, hi - lo) < self._p
        k = lo
        while k < hi:
            if k < self._on_until:
                stop = min(self._on_until, hi)
                out[k - lo:stop - lo] = True
                k = stop
                continue
            begin = max(k, self._next_start)
            hits = np.flatnonzero(starts[begin - lo:]) if begin < hi else ()
            if not len(hits):
                return
            j = begin + int(hits[0])
            u = uniform(self._seed, self.stream(4), j, 1)[0]
            length = 1 if self._log_q == 0.0 else 1 + int(math.log(u) / self._log_q)
            self._on_until = j + length
            self._next_start = self._on_until + 1
            k = j

    def _record(self, first: int, out: np.ndarray) -> None:
        """Keep the runs of ``out`` (samples ``first ..``), merged with the last one."""
        if not out.any():
            return
        m = out.astype(np.int8)
        d = np.diff(m, prepend=np.int8(0), append=np.int8(0))
        starts, ends = np.flatnonzero(d > 0), np.flatnonzero(d < 0)
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            self._add_run(first + a, first + b)

    def _add_run(self, a: int, b: int) -> None:
        """Keep the run of samples ``a .. b - 1``, merged with the last one if they touch."""
        if self.runs and self.runs[-1][1] == a:
            self.runs[-1][1] = b
        else:
            self.runs.append([a, b])
