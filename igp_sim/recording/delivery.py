"""Per-mesh-cycle statistics of the pump's delivery: flow, shaft torque, outlet pressure (numpy).

pump_node's ``delivery`` topic carries ``t, angle, flow, torque, outlet_pressure`` on the
sample grid of ``pressure``. ``DeliveryCycles`` cuts it into mesh cycles exactly as
``analysis.mesh_cycles`` cuts the pressures (cycle ``k`` covers the unwrapped drive angle
``[k, k + 1) * 2 pi / teeth_pinion``; a time step that is not positive or exceeds 1.5 sample
periods ends a gap-free run, whose first and last cycles are partial) and keeps, per cycle,
the mean, minimum and maximum of flow and torque and the mean outlet pressure. It is fed
message by message and holds no samples: only the running sums of the cycle in progress, so a
recording of any length is analysed in bounded memory.

Ripple of a cycle: ``(max - min) / |mean|`` (peak to peak over the mean; NaN for a zero mean).

Units: t s, flow m^3/s, torque N m, pressure Pa (gauge).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

__all__ = ['DELIVERY_CHANNELS', 'DeliveryCycles', 'DeliveryTable', 'summarize_delivery']

#: The channels of pump_node's delivery topic, in its order.
DELIVERY_CHANNELS = ('t', 'angle', 'flow', 'torque', 'outlet_pressure')

_FIELDS = ('cycle', 't_start', 't_end', 'samples', 'complete', 'flow_mean', 'flow_min',
           'flow_max', 'torque_mean', 'torque_min', 'torque_max', 'outlet_pressure_mean')


@dataclasses.dataclass
class DeliveryTable:
    """One entry per mesh cycle (arrays of equal length; see the module docstring)."""

    teeth_pinion: int
    cycle: np.ndarray
    t_start: np.ndarray
    t_end: np.ndarray
    samples: np.ndarray
    complete: np.ndarray
    flow_mean: np.ndarray
    flow_min: np.ndarray
    flow_max: np.ndarray
    torque_mean: np.ndarray
    torque_min: np.ndarray
    torque_max: np.ndarray
    outlet_pressure_mean: np.ndarray
    gaps: int = 0

    def __len__(self) -> int:
        return len(self.cycle)

    @property
    def flow_ripple(self) -> np.ndarray:
        """Peak to peak over the mean flow of each cycle."""
        return _ripple(self.flow_min, self.flow_max, self.flow_mean)

    @property
    def torque_ripple(self) -> np.ndarray:
        """Peak to peak over the mean torque of each cycle."""
        return _ripple(self.torque_min, self.torque_max, self.torque_mean)

    def rows(self) -> list[dict[str, Any]]:
        """The table as a list of dicts with the ripples (NaN -> None)."""
        columns = {name: getattr(self, name) for name in _FIELDS}
        columns['flow_ripple'] = self.flow_ripple
        columns['torque_ripple'] = self.torque_ripple
        out = []
        for i in range(len(self)):
            row = {}
            for name, values in columns.items():
                value = values[i].item()
                row[name] = None if isinstance(value, float) and not math.isfinite(value) \
                    else value
            out.append(row)
        return out


def _ripple(low: np.ndarray, high: np.ndarray, mean: np.ndarray) -> np.ndarray:
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.where(mean != 0, (high - low) / np.abs(mean), np.nan)


class DeliveryCycles:
    """Accumulate ``DeliveryTable`` rows from delivery samples fed in order (``add``)."""

    def __init__(self, teeth_pinion: int = 13, sample_period: float | None = None) -> None:
        if teeth_pinion < 1:
            raise ValueError(f'teeth_pinion must be a positive integer, got {teeth_pinion}')
        self.teeth_pinion = teeth_pinion
        self.cycle_angle = 2 * math.pi / teeth_pinion
        self._max_step = None if sample_period is None else 1.5 * sample_period
        self._rows: list[list[float]] = []
        self._open: list[float] | None = None  # the cycle in progress (a row being summed)
        self._open_starts = True  # it is the first cycle of its run
        self._last_t = math.nan
        self._last_angle = math.nan  # wrapped, and the unwrapped angle it continues
        self._theta = 0.0
        self.runs = 0

    def add(self, t: np.ndarray, angle: np.ndarray, flow: np.ndarray, torque: np.ndarray,
            outlet_pressure: np.ndarray) -> None:
        """Feed the next samples (recording order; one message, or many)."""
        arrays = [np.asarray(a, dtype=np.float64) for a in (t, angle, flow, torque,
                                                             outlet_pressure)]
        if len({len(a) for a in arrays}) != 1:
            raise ValueError('t, angle, flow, torque and outlet_pressure must have the same '
                             'length')
        t, angle = arrays[0], arrays[1]
        if not len(t):
            return
        if self._max_step is None:
            steps = np.diff(t)
            steps = steps[steps > 0]
            if not len(steps):  # (a single sample: nothing to learn the period from yet)
                steps = np.array([math.inf])
            self._max_step = 1.5 * float(np.median(steps))
        previous = np.concatenate(([self._last_t], t[:-1]))
        dt = t - previous  # (NaN before the first sample ever: a new run)
        breaks = np.flatnonzero(~((dt > 0) & (dt <= self._max_step)))
        edges = np.unique(np.concatenate(([0], breaks, [len(t)])))
        new_run = set(breaks.tolist())
        for a, b in zip(edges[:-1], edges[1:]):
            if a in new_run:
                self._close(ends_run=True)
                self.runs += 1
                theta = np.unwrap(angle[a:b])
            else:  # the run goes on: the unwrapped angle too
                theta = np.unwrap(np.concatenate(([self._last_angle], angle[a:b])))[1:]
                theta += self._theta - self._last_angle
            self._feed(t[a:b], theta, *(x[a:b] for x in arrays[2:]))
            self._last_t, self._last_angle = float(t[b - 1]), float(angle[b - 1])
            self._theta = float(theta[-1])

    def _feed(self, t: np.ndarray, theta: np.ndarray, flow: np.ndarray, torque: np.ndarray,
              p_out: np.ndarray) -> None:
        k = np.floor(theta / self.cycle_angle).astype(np.int64)
        starts = np.concatenate(([0], np.flatnonzero(np.diff(k)) + 1))
        ends = np.concatenate((starts[1:], [len(t)]))
        sums = [np.add.reduceat(x, starts) for x in (flow, torque, p_out)]
        with np.errstate(invalid='ignore'):
            lows = [np.fmin.reduceat(x, starts) for x in (flow, torque)]
            highs = [np.fmax.reduceat(x, starts) for x in (flow, torque)]
        for j, (a, b) in enumerate(zip(starts, ends)):
            row = [float(k[a]), float(t[a]), float(t[b - 1]), float(b - a),
                   sums[0][j], lows[0][j], highs[0][j], sums[1][j], lows[1][j], highs[1][j],
                   sums[2][j]]
            open_row = self._open
            if j == 0 and open_row is not None and open_row[0] == row[0]:
                open_row[2] = row[2]
                open_row[3] += row[3]
                for i in (4, 7, 10):
                    open_row[i] += row[i]
                for i in (5, 8):
                    open_row[i] = np.fmin(open_row[i], row[i])
                for i in (6, 9):
                    open_row[i] = np.fmax(open_row[i], row[i])
                continue
            if open_row is not None:
                self._close(ends_run=False)
            self._open = row

    def _close(self, ends_run: bool) -> None:
        """Put the cycle in progress into the table (partial if it starts or ends a run)."""
        row = self._open
        if row is None:
            return
        complete = not (self._open_starts or ends_run)
        self._rows.append(row + [complete])
        self._open = None
        self._open_starts = ends_run

    def finish(self) -> DeliveryTable:
        """The table over everything fed (the cycle in progress ends its run: partial)."""
        self._close(ends_run=True)
        rows = self._rows
        data = np.array([r[:11] for r in rows], dtype=np.float64).reshape(-1, 11)
        n = np.maximum(data[:, 3], 1.0)
        return DeliveryTable(
            teeth_pinion=self.teeth_pinion, cycle=data[:, 0].astype(np.int64),
            t_start=data[:, 1], t_end=data[:, 2], samples=data[:, 3].astype(np.int64),
            complete=np.array([r[11] for r in rows], dtype=bool),
            flow_mean=data[:, 4] / n, flow_min=data[:, 5], flow_max=data[:, 6],
            torque_mean=data[:, 7] / n, torque_min=data[:, 8], torque_max=data[:, 9],
            outlet_pressure_mean=data[:, 10] / n, gaps=max(0, self.runs - 1))


def _stats(values: np.ndarray) -> dict[str, float | None]:
    finite = values[np.isfinite(values)]
    if not len(finite):
        return {'mean': None, 'min': None, 'max': None}
    return {'mean': float(finite.mean()), 'min': float(finite.min()),
            'max': float(finite.max())}


def summarize_delivery(table: DeliveryTable) -> dict[str, Any]:
    """Over the complete cycles (all if none is complete): mean flow and torque (sample
    weighted), the per-cycle ripples and the mean outlet pressure.
    """
    use = table.complete if table.complete.any() else np.ones(len(table), dtype=bool)
    weights = table.samples[use].astype(np.float64)
    total = float(weights.sum())

    def mean(values: np.ndarray) -> float | None:
        if not total:
            return None
        return float((values[use] * weights).sum() / total)

    return {
        'cycles': int(len(table)), 'complete_cycles': int(table.complete.sum()),
        'gaps': int(table.gaps),
        'mean_flow': mean(table.flow_mean), 'mean_torque': mean(table.torque_mean),
        'mean_outlet_pressure': mean(table.outlet_pressure_mean),
        'flow_ripple': _stats(table.flow_ripple[use]),
        'torque_ripple': _stats(table.torque_ripple[use]),
        'outlet_pressure': _stats(table.outlet_pressure_mean[use]),
    }
