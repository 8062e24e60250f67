"""The bench instrument: two transducers (p1, p2) and the fault list over a stream's samples.

Pure numpy, no ROS; the node calls ``Instrument.process`` on each chunk of ideal pressures
before publishing and ``Instrument.message_fate`` on each message. Samples are addressed by
their index k in the stream (``t = k / sample_rate``), so the output for a given seed, inputs
and fault list does not depend on how the samples are grouped into chunks or messages.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence

import numpy as np

from igp_sim.instrument.faults import ADDITIVE_KINDS, Fault
from igp_sim.instrument.noise import standard_normal, stream_id, uniform
from igp_sim.instrument.transducer import Transducer, TransducerSettings

__all__ = ['Instrument', 'warm_up']

_IDEAL = TransducerSettings()


class Instrument:
    """Transducer model and fault injection for the channels p1, p2 of one stream."""

    def __init__(self, settings: TransducerSettings, sample_rate: float,
                 faults: Sequence[Fault] = ()) -> None:
        self.sample_rate = float(sample_rate)
        self._transducer = Transducer(settings, sample_rate)
        self._settings = settings
        self.faults = faults
        #: changes set at run time: (sample index, settings or None, faults or None)
        self._pending: list[tuple[int, TransducerSettings | None, tuple[Fault, ...] | None]] = []
        self._lock = threading.Lock()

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
        self._settings = settings
        self._transducer.settings = settings  # new bandwidth or damping: at rest again

    @property
    def faults(self) -> tuple[Fault, ...]:
        """The fault list in force; setting it replaces the whole list (``()`` clears)."""
        return self._faults

    @faults.setter
    def faults(self, faults: Sequence[Fault]) -> None:
        faults = tuple(faults)
        #: (fault, (first, end) sample-index window), swapped in one assignment so that a
        #: reader on another thread (diagnostics) never sees half a list
        self._windows = tuple((f, (self._index(f.start), self._index(f.end))) for f in faults)
        self._faults = faults
        self._held: dict[tuple[int, int], float] = {}  # (entry, channel) -> stuck reading
        self._seen: set[str] = set()  # labels of faults that acted since take_seen

    def _index(self, t: float) -> float:
        """The first sample index k with k / sample_rate >= t (t within 1e-9 of a sample
        counts as on it, so that start + duration lands on the grid); inf stays inf.
        """
        if math.isinf(t):
            return t
        return math.ceil(t * self.sample_rate - 1e-9)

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
        return self._settings == _IDEAL and not self._faults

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
        end - 1`` need nothing else: no change is scheduled before ``end`` and no fault's
        window touches them (``sensor_kernel.sense`` on them, on that state, then gives what
        ``process`` would); else None.
        """
        with self._lock:
            if self._pending and self._pending[0][0] < end:
                return None
        if any(k0 < end and k1 > first for _, (k0, k1) in self._windows):
            return None
        t = self._transducer
        return t.coefficients, t.state, t.key

    def times(self, first: int, n: int) -> np.ndarray:
        """Stream times of samples ``first .. first + n - 1``, s (k / sample_rate exactly)."""
        return np.arange(first, first + n) / self.sample_rate

    def process(self, first: int, pressures: np.ndarray) -> np.ndarray:
        """The readings for the ideal ``pressures`` (n x 2: p1, p2, Pa gauge) of samples
        ``first ..``; a new array, NaN where a cell does not exist or a ``nan`` fault acts.
        """
        ideal = np.asarray(pressures, dtype=np.float64)
        n = len(ideal)
        change = self._apply_due(first)
        if change is not None and change < first + n:  # split at the change
            cut = change - first
            return np.concatenate([self._process(first, ideal[:cut]),
                                   self.process(change, ideal[cut:])])
        return self._process(first, ideal)

    def _process(self, first: int, ideal: np.ndarray) -> np.ndarray:
        if self.ideal:
            return ideal.copy()
        n = len(ideal)
        t = self.times(first, n)
        k = np.arange(first, first + n)
        windows = [(fault, (k >= k0) & (k < k1))
                   for fault, (k0, k1) in self._windows if k0 < first + n and k1 > first]
        if windows:
            with self._lock:
                self._seen.update(fault.label for fault, _ in windows)
        seed = self._settings.seed
        out = self._transducer.respond(ideal)
        for fault, mask in windows:
            if fault.kind in ADDITIVE_KINDS:
                for c in fault.channels:
                    self._add(fault, mask, out[:, c], t, seed, c, first)
        self._transducer.add_noise(out, first)
        self._transducer.digitise(out)
        for fault, mask in windows:
            for c in fault.channels:
                y = out[:, c]
                if fault.kind == 'stuck':
                    key = (fault.index, c)
                    if key not in self._held:
                        self._held[key] = float(y[np.argmax(mask)])
                    y[mask] = self._held[key]
                elif fault.kind == 'saturate':
                    s = self._settings
                    y[mask] = s.range_min if fault.value < 0 else s.range_max
                elif fault.kind == 'nan':
                    y[mask] = math.nan
        return out

    def _add(self, fault: Fault, mask: np.ndarray, y: np.ndarray, t: np.ndarray, seed: int,
             channel: int, first: int) -> None:
        """Apply an additive or multiplicative fault to ``y`` in place where ``mask``."""
        if fault.kind == 'offset':
            y[mask] += fault.value
        elif fault.kind == 'gain':
            y[mask] *= fault.value
        elif fault.kind == 'drift':
            y[mask] += fault.value * (t[mask] - fault.start)
        elif fault.kind == 'noise':
            draws = standard_normal(seed, stream_id(1, fault.index, channel), first, len(y))
            y[mask] += fault.value * draws[mask]
        elif fault.kind == 'spike':
            draws = uniform(seed, stream_id(2, fault.index, channel), first, len(y))
            y[mask & (draws < fault.rate / self.sample_rate)] += fault.value

    def message_fate(self, first: int, n: int) -> tuple[bool, float]:
        """``(dropped, delay_s)`` of the message of samples ``first .. first + n - 1``: dropped
        if a ``dropout`` covers any of its samples; delayed by the largest ``delay`` in force
        at its last sample.
        """
        last = first + n - 1
        dropped, delay = False, 0.0
        for fault, (k0, k1) in self._windows:
            if fault.kind == 'dropout' and k0 <= last and first < k1:
                dropped = True
            elif fault.kind == 'delay' and k0 <= last < k1:
                delay = max(delay, fault.value)
            else:
                continue
            with self._lock:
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
        """Labels (``kind:channel``) of the faults in force at stream time ``t``, sorted."""
        k = self._index(t)
        return sorted({fault.label for fault, (k0, k1) in self._windows if k0 <= k < k1})


def warm_up() -> None:
    """Compile the transducer's kernels now (or load them from the cache: milliseconds), so
    that the first message with a real transducer does not wait for the compiler.
    """
    settings = TransducerSettings(bandwidth=1000.0, noise=1.0, resolution=1.0)
    Instrument(settings, 20_000.0).process(0, np.ones((4, 4))[:, 2:4])
