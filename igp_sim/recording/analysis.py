"""Per-mesh-cycle statistics of the trapped-oil pressures (pure numpy).

A mesh cycle is ``2 pi / teeth_pinion`` of drive angle; cycle ``k`` covers the unwrapped drive
angle ``[k, k + 1) * 2 pi / teeth_pinion``, so cycle boundaries sit at the same drive angles in
every recording. The sample stream is cut into gap-free segments (a gap is a time step that is
not positive or exceeds 1.5 sample periods, e.g. a lost message); the first and last cycle of
every segment are partial (``complete`` False) and left out of the summary.

Units: t s, angles rad, pressures Pa (gauge), speed rad/s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ['CycleTable', 'CycleAccumulator', 'MissingRun', 'account_missing', 'mesh_cycles',
           'missing_runs', 'summarize', 'segments']

_FIELDS = ('cycle', 't_start', 't_end', 'samples', 'complete', 'speed',
           'p1_max', 'p1_max_angle', 'p1_max_phase', 'p1_min',
           'p2_max', 'p2_max_angle', 'p2_max_phase', 'p2_min')


@dataclasses.dataclass
class CycleTable:
    """One entry per mesh cycle (arrays of equal length).

    ``cycle`` is the absolute cycle number ``floor(theta / cycle_angle)``; ``*_max_angle`` the
    drive angle of the peak, wrapped to [0, 2 pi); ``*_max_phase`` its angle from the start of
    the mesh cycle, [0, cycle_angle); ``speed`` the drive speed over the cycle (least-squares
    slope of the drive angle over time).
    """

    teeth_pinion: int
    cycle: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    samples: np.ndarray
    complete: np.ndarray
    speed: np.ndarray
    p1_max: np.ndarray
    p1_max_angle: np.ndarray
    p1_max_phase: np.ndarray
    p1_min: np.ndarray
    p2_max: np.ndarray
    p2_max_angle: np.ndarray
    p2_max_phase: np.ndarray
    p2_min: np.ndarray
    first: np.ndarray | None = None  #: index of the cycle's first sample in the input
    gaps: int = 0

    @property
    def cycle_angle(self) -> float:
        """Drive angle of one mesh cycle, rad."""
        return 2 * math.pi / self.teeth_pinion

    def __len__(self) -> int:
        return len(self.cycle)

    def rows(self) -> list[dict[str, Any]]:
        """The table as a list of dicts (NaN -> None, numpy scalars -> Python)."""
        columns = {name: getattr(self, name) for name in _FIELDS}
        out = []
        for i in range(len(self)):
            row: dict[str, Any] = {}
            for name, values in columns.items():
                value = values[i].item()
                if isinstance(value, float) and not math.isfinite(value):
                    value = None
                row[name] = value
            out.append(row)
        return out


def segments(t: np.ndarray, max_step: float | None = None) -> list[slice]:
    """Split sample indices into gap-free runs; ``max_step`` defaults to 1.5 median steps."""
    n = len(t)
    if n == 0:
        return []
    if n == 1:
        return [slice(0, 1)]
    dt = np.diff(t)
    if max_step is None:
        positive = dt[dt > 0]
        max_step = 1.5 * float(np.median(positive)) if len(positive) else math.inf
    breaks = np.flatnonzero(~((dt > 0) & (dt <= max_step))) + 1
    edges = np.concatenate(([0], breaks, [n]))
    return [slice(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def _cycle_slopes(t: np.ndarray, theta: np.ndarray, starts: np.ndarray,
                  lengths: np.ndarray) -> np.ndarray:
    """Least-squares d theta / d t over each cycle (rad/s); NaN for a single sample.

    Times and angles are taken relative to each cycle's first sample, so large absolute
    times (epoch seconds) cost no precision in the sums.
    """
    tl = t - np.repeat(t[starts], lengths)
    al = theta - np.repeat(theta[starts], lengths)
    n = lengths.astype(np.float64)
    st, sa = np.add.reduceat(tl, starts), np.add.reduceat(al, starts)
    stt, sta = np.add.reduceat(tl * tl, starts), np.add.reduceat(tl * al, starts)
    with np.errstate(invalid='ignore', divide='ignore'):
        slope = (sta - st * sa / n) / (stt - st * st / n)
    return np.where(lengths > 1, slope, np.nan)


def _segment_cycles(t: np.ndarray, angle: np.ndarray, p1: np.ndarray, p2: np.ndarray,
                    cycle_angle: float, offset: int, theta: np.ndarray | None = None,
                    starts_segment: bool = True, ends_segment: bool = True
                    ) -> dict[str, np.ndarray]:
    """Cycles of one gap-free run (or a piece of one that ends at a cycle boundary, with
    ``theta`` the unwrapped drive angle continuing the earlier pieces); its first cycle is
    partial if the piece starts the run, its last if it ends it.
    """
    if theta is None:
        theta = np.unwrap(angle)
    k = np.floor(theta / cycle_angle).astype(np.int64)
    starts = np.concatenate(([0], np.flatnonzero(np.diff(k)) + 1))
    ends = np.concatenate((starts[1:], [len(t)]))
    lengths = ends - starts
    last = ends - 1
    idx = np.arange(len(t))
    out: dict[str, np.ndarray] = {
        'cycle': k[starts], 't_start': t[starts], 't_end': t[last], 'samples': lengths,
        'first': starts + offset,
    }
    complete = np.ones(len(starts), dtype=bool)
    if starts_segment:
        complete[0] = False
    if ends_segment:
        complete[-1] = False
    out['complete'] = complete
    out['speed'] = _cycle_slopes(t, theta, starts, lengths)
    for name, p in (('p1', p1), ('p2', p2)):
        with np.errstate(invalid='ignore'):
            peak = np.fmax.reduceat(p, starts)
            low = np.fmin.reduceat(p, starts)
        at_peak = p == np.repeat(peak, lengths)
        first = np.minimum.reduceat(np.where(at_peak, idx, len(t)), starts)
        valid = first < len(t)
        safe = np.where(valid, first, 0)
        out[f'{name}_max'] = peak
        out[f'{name}_min'] = low
        out[f'{name}_max_angle'] = np.where(valid, np.mod(angle[safe], 2 * math.pi), np.nan)
        out[f'{name}_max_phase'] = np.where(
            valid, theta[safe] - k[starts] * cycle_angle, np.nan)
    return out


def mesh_cycles(t: np.ndarray, angle: np.ndarray, p1: np.ndarray, p2: np.ndarray,
                teeth_pinion: int = 13, max_step: float | None = None) -> CycleTable:
    """Per-cycle peak and minimum of ``p1`` and ``p2``, the drive angle of each peak, the speed.

    ``t`` (s) must be in recording order; ``angle`` is the drive angle in rad (wrapped or not).
    """
    if teeth_pinion < 1:
        raise ValueError(f'teeth_pinion must be a positive integer, got {teeth_pinion}')
    arrays = [np.asarray(a, dtype=np.float64) for a in (t, angle, p1, p2)]
    if len({len(a) for a in arrays}) != 1:
        raise ValueError('t, angle, p1 and p2 must have the same length')
    t, angle, p1, p2 = arrays
    cycle_angle = 2 * math.pi / teeth_pinion
    parts = [_segment_cycles(t[s], angle[s], p1[s], p2[s], cycle_angle, s.start)
             for s in segments(t, max_step)]
    names = _FIELDS + ('first',)
    if parts:
        columns = {name: np.concatenate([p[name] for p in parts]) for name in names}
    else:
        columns = {name: np.zeros(0, dtype=bool if name == 'complete' else
                                  np.int64 if name in ('cycle', 'samples', 'first')
                                  else np.float64)
                   for name in names}
    return CycleTable(teeth_pinion=teeth_pinion, gaps=max(0, len(parts) - 1), **columns)


def _empty_columns() -> dict[str, np.ndarray]:
    return {name: np.zeros(0, dtype=bool if name == 'complete' else
                           np.int64 if name in ('cycle', 'samples', 'first') else np.float64)
            for name in _FIELDS + ('first',)}


class CycleAccumulator:
    """``mesh_cycles`` over samples fed block by block (``add``), for recordings too large to
    hold: memory is one block plus the samples of the cycle in progress, and the cycle table.

    ``finish`` returns the table ``mesh_cycles`` gives for all samples at once, except that
    the gap threshold ``max_step`` (if not given) is 1.5 median steps of the first block with
    at least ``_STEP_SAMPLES`` steps rather than of the whole recording (the same on the pump's
    exact sample grid), and angles may differ in the last bits (the drive angle is unwrapped
    piece by piece).
    """

    _STEP_SAMPLES = 1000

    def __init__(self, teeth_pinion: int = 13, max_step: float | None = None,
                 first_index: int = 0) -> None:
        if teeth_pinion < 1:
            raise ValueError(f'teeth_pinion must be a positive integer, got {teeth_pinion}')
        self.teeth_pinion = teeth_pinion
        self.cycle_angle = 2 * math.pi / teeth_pinion
        self.max_step = max_step
        self._parts: list[dict[str, np.ndarray]] = []
        self._pending: list[np.ndarray] | None = None  # t, angle, p1, p2, theta of the tail
        self._pending_starts = True  # the tail holds its run's first cycle
        self._index = first_index  # sample index of the tail's first sample
        self._runs = 0
        self._early: list[np.ndarray] = []  # samples held until max_step is known

    def add(self, t: np.ndarray, angle: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> None:
        """Feed the next samples (in recording order)."""
        block = [np.asarray(a, dtype=np.float64) for a in (t, angle, p1, p2)]
        if len({len(a) for a in block}) != 1:
            raise ValueError('t, angle, p1 and p2 must have the same length')
        if self.max_step is None:
            self._early.append(np.column_stack(block))
            held = sum(len(b) for b in self._early)
            if held <= self._STEP_SAMPLES:
                return
            self._release_early()
            return
        self._feed(block)

    def _release_early(self) -> None:
        early = np.concatenate(self._early) if self._early else np.zeros((0, 4))
        self._early = []
        dt = np.diff(early[:, 0])
        positive = dt[dt > 0]
        self.max_step = 1.5 * float(np.median(positive)) if len(positive) else math.inf
        if len(early):
            self._feed([np.ascontiguousarray(early[:, i]) for i in range(4)])

    def _feed(self, block: list[np.ndarray]) -> None:
        assert self.max_step is not None
        if not len(block[0]):
            return
        pending = self._pending
        if pending is not None:
            t, angle, p1, p2 = (np.concatenate((a, b)) for a, b in zip(pending[:4], block))
        else:
            t, angle, p1, p2 = block
        dt = np.diff(t)
        breaks = np.flatnonzero(~((dt > 0) & (dt <= self.max_step))) + 1
        edges = np.concatenate(([0], breaks, [len(t)])).astype(np.int64)
        for run, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
            continued = run == 0 and pending is not None
            if continued:
                # the tail's unwrapped angle, continued over the new samples of this run
                held = pending[4]
                more = np.unwrap(np.concatenate((held[-1:], angle[len(held):b])))
                theta = np.concatenate((held, more[1:]))
                starts = self._pending_starts
            else:
                theta = np.unwrap(angle[a:b])
                starts = True
                self._runs += 1
            last = run == len(edges) - 2
            if not last:
                self._emit(t[a:b], angle[a:b], p1[a:b], p2[a:b], theta, a, starts, True)
                continue
            k = np.floor(theta / self.cycle_angle)
            changes = np.flatnonzero(np.diff(k)) + 1
            cut = int(changes[-1]) if len(changes) else 0
            if cut:
                self._emit(t[a:a + cut], angle[a:a + cut], p1[a:a + cut], p2[a:a + cut],
                           theta[:cut], a, starts, False)
                starts = False
            self._pending = [t[a + cut:b], angle[a + cut:b], p1[a + cut:b], p2[a + cut:b],
                             theta[cut:]]
            self._pending_starts = starts
            self._index += a + cut

    def _emit(self, t: np.ndarray, angle: np.ndarray, p1: np.ndarray, p2: np.ndarray,
              theta: np.ndarray, start: int, starts: bool, ends: bool) -> None:
        self._parts.append(_segment_cycles(t, angle, p1, p2, self.cycle_angle,
                                           self._index + start, theta, starts, ends))

    def finish(self) -> CycleTable:
        """The table over everything fed."""
        if self.max_step is None:
            self._release_early()
        if self._pending is not None and len(self._pending[0]):
            t, angle, p1, p2, theta = self._pending
            self._emit(t, angle, p1, p2, theta, 0, self._pending_starts, True)
            self._pending = None
        names = _FIELDS + ('first',)
        columns = ({name: np.concatenate([p[name] for p in self._parts]) for name in names}
                   if self._parts else _empty_columns())
        return CycleTable(teeth_pinion=self.teeth_pinion, gaps=max(0, self._runs - 1),
                          **columns)


def _stats(values: np.ndarray) -> dict[str, float | None]:
    finite = values[np.isfinite(values)]
    if not len(finite):
        return {'mean': None, 'min': None, 'max': None, 'std': None}
    return {'mean': float(finite.mean()), 'min': float(finite.min()),
            'max': float(finite.max()), 'std': float(finite.std())}


def _circular_mean(phase: np.ndarray, period: float) -> float | None:
    finite = phase[np.isfinite(phase)]
    if not len(finite):
        return None
    z = np.exp(2j * math.pi * finite / period).mean()
    return float(np.mod(np.angle(z) * period / (2 * math.pi), period))


def summarize(table: CycleTable) -> dict[str, Any]:
    """Summary over the complete cycles (all cycles if none is complete)."""
    use = table.complete if table.complete.any() else np.ones(len(table), dtype=bool)
    summary: dict[str, Any] = {
        'teeth_pinion': table.teeth_pinion,
        'cycle_angle': table.cycle_angle,
        'cycles': int(len(table)),
        'complete_cycles': int(table.complete.sum()),
        'gaps': int(table.gaps),
        't_start': float(table.t_start[0]) if len(table) else None,
        't_end': float(table.t_end[-1]) if len(table) else None,
        'speed': _stats(table.speed[use]),
    }
    for name in ('p1', 'p2'):
        summary[f'{name}_max'] = _stats(getattr(table, f'{name}_max')[use])
        summary[f'{name}_min'] = _stats(getattr(table, f'{name}_min')[use])
        summary[f'{name}_max_phase_mean'] = _circular_mean(
            getattr(table, f'{name}_max_phase')[use], table.cycle_angle)
    return summary


@dataclasses.dataclass(frozen=True)
class MissingRun:
    """Stream samples ``first .. last`` (indices, ``k = t * sample_rate``) missing between two
    consecutive messages of one stream; ``at`` is the number of samples recorded before them.
    """

    at: int
    first: int
    last: int

    @property
    def samples(self) -> int:
        return self.last - self.first + 1

    def message_slots(self, samples_per_message: int) -> range:
        """The message numbers j (samples ``j N .. j N + N - 1``) the run holds samples of."""
        return range(self.first // samples_per_message, self.last // samples_per_message + 1)


def missing_runs(message_t: np.ndarray, message_samples: np.ndarray,
                 sample_rate: float) -> list[MissingRun]:
    """The samples missing inside each stream of a sample topic: between consecutive messages
    whose ``t`` goes on (a ``t`` that goes back starts another stream, not a gap).

    ``message_t``: the first and last ``t`` of each message (messages x 2, s); sample k of a
    pump stream has ``t = k / sample_rate`` exactly, so ``round(t * sample_rate)`` is its index.
    """
    bounds = np.asarray(message_t, dtype=np.float64).reshape(-1, 2)
    if len(bounds) < 2:
        return []
    first = np.rint(bounds[1:, 0] * sample_rate).astype(np.int64)
    last = np.rint(bounds[:-1, 1] * sample_rate).astype(np.int64)
    at = np.cumsum(np.asarray(message_samples, dtype=np.int64))[:-1]
    gap = (bounds[1:, 0] > bounds[:-1, 1]) & (first > last + 1)
    return [MissingRun(int(a), int(k0) + 1, int(k1) - 1)
            for a, k0, k1 in zip(at[gap], last[gap], first[gap])]


def account_missing(runs: list[MissingRun], dropouts: list[Any] | None,
                    segment_starts: list[int], samples_per_message: int) -> dict[str, Any]:
    """How many messages the ``runs`` miss, and how many of them ``dropouts`` removed.

    ``dropouts``: the ``dropout`` windows of the recording's fault events
    (``fault_events.FaultWindow``), or None when it has no events topic; a window counts for
    the runs of the stream its start event was recorded in (``segment_starts``: the first
    sample of each stream). A message slot of a run inside a dropout's messages was dropped by
    the fault; the others are ``other`` (lost on the way, or before the recorder).
    """
    import bisect

    def stream(at: int) -> int:
        return bisect.bisect_right(segment_starts, at) - 1

    n = samples_per_message
    messages = sum(len(run.message_slots(n)) for run in runs)
    out: dict[str, Any] = {'gaps': len(runs), 'samples': sum(r.samples for r in runs),
                           'messages': messages, 'dropped_by_faults': None, 'other': None}
    if dropouts is None:
        return out
    dropped = 0
    for run in runs:
        where = stream(run.at - 1)
        slots = set(run.message_slots(n))
        covered: set[int] = set()
        for window in dropouts:
            if stream(window.at) != where:
                continue
            last = window.last if window.last is not None else run.last
            covered |= slots & set(range(window.first // n, last // n + 1))
        dropped += len(covered)
    out.update(dropped_by_faults=dropped, other=messages - dropped)
    return out
