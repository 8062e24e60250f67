"""Incremental, real-time integration of the trapped-oil pressures on a fixed sample grid.

TEMPORARY STUB: the interface is final, the numbers are not (a sealed-cell toy). The real
implementation replaces the body of ``PressureStream.advance`` without changing the API.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.parameters import ModelParameters

PRESSURE_CHANNELS = ('t', 'angle', 'p1', 'p2')
VOLUME_CHANNELS = ('t', 'angle', 'V1', 'V2', 'V')


@dataclasses.dataclass
class StreamChunk:
    """N consecutive samples. Units: t s, angle rad (drive angle wrapped to [0, 2 pi)),
    p1/p2 Pa gauge, V1/V2/V m^3. NaN where the cell does not exist at that sample."""

    t: np.ndarray
    angle: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    V: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def pressure_rows(self) -> np.ndarray:
        """N x 4 array in ``PRESSURE_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.p1, self.p2])

    def volume_rows(self) -> np.ndarray:
        """N x 5 array in ``VOLUME_CHANNELS`` order."""
        return np.column_stack([self.t, self.angle, self.V1, self.V2, self.V])


class PressureStream:
    """Advance the pump from sample to sample at piecewise-constant speed and port pressures.

    Sample k lies at ``start_time + k / sample_rate`` exactly (never accumulated).
    """

    def __init__(self, params: ModelParameters, sample_rate: float, start_time: float = 0.0,
                 start_angle: float = 0.0) -> None:
        if not (sample_rate > 0 and math.isfinite(sample_rate)):
            raise ValueError(f'sample_rate must be a positive finite number, got {sample_rate!r}')
        self.params = params
        self.sample_rate = float(sample_rate)
        self.start_time = float(start_time)
        self._angle = float(start_angle)
        self.samples_produced = 0
        self._pending: ModelParameters | None = None
        self.status = 'ok'

    @property
    def next_time(self) -> float:
        """Simulation time of the next sample to be produced, s."""
        return self.start_time + self.samples_produced / self.sample_rate

    def set_parameters(self, params: ModelParameters) -> None:
        """Queue new parameters; they apply from the next cell birth."""
        self._pending = params

    def advance(self, n: int, speed: float, inlet_pressure: float, outlet_pressure: float
                ) -> StreamChunk:
        """Produce the next ``n`` samples with ``speed`` (rad/s) and port pressures (Pa gauge)."""
        if self._pending is not None:
            self.params, self._pending = self._pending, None
        k = self.samples_produced + np.arange(n)
        t = self.start_time + k / self.sample_rate
        angle = self._angle + speed * (np.arange(1, n + 1) / self.sample_rate)
        self._angle = float(angle[-1]) if n else self._angle
        phase = np.mod(angle, 2 * math.pi / self.params.teeth_pinion)
        v = 1e-7 * (1.2 + np.cos(phase * self.params.teeth_pinion))
        p = outlet_pressure + 1e6 * np.sin(phase * self.params.teeth_pinion)
        self.samples_produced += n
        return StreamChunk(t=t, angle=np.mod(angle, 2 * math.pi), p1=p, p2=p.copy(), V1=v,
                           V2=v.copy(), V=2 * v)
