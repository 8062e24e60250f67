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

__all__ = ['CycleTable', 'mesh_cycles', 'summarize', 'segments']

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
                    cycle_angle: float, offset: int) -> dict[str, np.ndarray]:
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
    complete[0] = complete[-1] = False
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
