"""Incremental, real-time integration of the trapped-oil pressures on a fixed sample grid.

The pump's cells come in tooth pairs ("generations"): pair k is pair 0 turned by k mesh periods
(2 pi/z1), so its local drive angle is phi - 2 pi k/z1. Each pair's V1 and V2 live longer than a
mesh period, so two pairs can be alive at once. The stream reports, for each channel, the most
recently born cell of that kind (the one a transducer would see entering the mesh zone).

Sample k lies at ``start_time + k / sample_rate`` exactly (never accumulated). Sample 0 is the
initial state; ``advance(n, ...)`` integrates the n intervals that end at the next n samples
with the inputs given, so a new speed acts from the interval after the last sample already
produced.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from igp_sim.core.pressure import PressureModel
from igp_sim.core.stepping import integrate
from igp_sim.parameters import ModelParameters

PRESSURE_CHANNELS = ('t', 'angle', 'p1', 'p2')
VOLUME_CHANNELS = ('t', 'angle', 'V1', 'V2', 'V')

#: Largest drive-angle step of the integrator, rad (about 240 steps per mesh period at z1 = 13).
MAX_STEP_ANGLE = 2e-3


@dataclasses.dataclass
class StreamChunk:
    """N consecutive samples. Units: t s, angle rad (drive angle wrapped to [0, 2 pi)),
    p1/p2 Pa gauge, V1/V2/V m^3. NaN where the cell does not exist at that sample.
    """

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


@dataclasses.dataclass
class _Pair:
    model: PressureModel
    p1: float = math.nan
    p2: float = math.nan


class PressureStream:
    """Advance the pump from sample to sample at piecewise-constant speed and port pressures."""

    def __init__(self, params: ModelParameters | PressureModel, sample_rate: float,
                 start_time: float = 0.0, start_angle: float = 0.0,
                 variant: str = 'consistent') -> None:
        if not (math.isfinite(sample_rate) and sample_rate > 0):
            raise ValueError(f'sample_rate must be a positive finite number, got {sample_rate!r}')
        model = params if isinstance(params, PressureModel) else \
            PressureModel.build(params, variant)
        self._model = model
        self.sample_rate = float(sample_rate)
        self.start_time = float(start_time)
        self.samples_produced = 0
        self.status = 'ok'
        self._phi = float(start_angle)  # unwrapped drive angle, rad
        self._period = model.geometry.mesh_period
        self._pairs: dict[int, _Pair] = {}
        self._next_pair = math.floor((self._phi - model.span[1]) / self._period) + 1
        self._warm = False
        self._failures = 0

    # --- state ---------------------------------------------------------------------------------
    @property
    def params(self) -> ModelParameters:
        """Parameters of the model that new tooth pairs are born with."""
        return self._model.params

    @property
    def model(self) -> PressureModel:
        """The model that new tooth pairs are born with."""
        return self._model

    @property
    def next_time(self) -> float:
        """Simulation time of the next sample to be produced, s."""
        return self.start_time + self.samples_produced / self.sample_rate

    @property
    def angle(self) -> float:
        """Drive angle of the last sample, rad (unwrapped)."""
        return self._phi

    def set_parameters(self, params: ModelParameters) -> None:
        """Build a model for ``params``; new tooth pairs (next cell birth on) use it."""
        self.set_model(PressureModel.build(params, self._model.variant))

    def set_model(self, model: PressureModel) -> None:
        """Use a pre-built model from the next cell birth on (teeth_pinion must not change)."""
        if not math.isclose(model.geometry.mesh_period, self._period, rel_tol=1e-12):
            raise ValueError('teeth_pinion cannot change while the stream runs')
        self._model = model

    # --- integration ---------------------------------------------------------------------------
    def advance(self, n: int, speed: float, inlet_pressure: float, outlet_pressure: float
                ) -> StreamChunk:
        """Produce the next ``n`` samples with ``speed`` (rad/s) and port pressures (Pa gauge)."""
        for name, value in (('speed', speed), ('inlet_pressure', inlet_pressure),
                            ('outlet_pressure', outlet_pressure)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite, got {value!r}')
        if n < 0:
            raise ValueError(f'sample count must be >= 0, got {n}')
        out = np.full((7, n), np.nan)
        dt = 1.0 / self.sample_rate
        if not self._warm:
            self._warm_start(speed, inlet_pressure, outlet_pressure)
        for j in range(n):
            k = self.samples_produced
            if k > 0:
                self._step(dt, speed, inlet_pressure, outlet_pressure)
            out[0, j] = self.start_time + k * dt
            out[1:, j] = self._sample()
            self.samples_produced += 1
        out[1] = np.mod(out[1], 2 * math.pi)
        return StreamChunk(*out)

    def _admit_pairs(self, phi_max: float) -> None:
        """Create the pairs whose first birth lies at or before phi_max."""
        while self._phi_of(self._next_pair) + self._model.span[0] <= phi_max:
            self._pairs[self._next_pair] = _Pair(self._model)
            self._next_pair += 1

    def _phi_of(self, k: int) -> float:
        return k * self._period

    def _warm_start(self, speed: float, p_in: float, p_out: float) -> None:
        """Put the cells that already exist at the start on their periodic solution."""
        self._warm = True
        self._admit_pairs(self._phi)
        omega = speed if speed > 0 else self._model.params.speed
        for k, pair in self._pairs.items():
            local = self._phi - self._phi_of(k)
            first = pair.model.span[0]
            if local <= first:
                continue
            if omega > 0:
                _, pair.p1, pair.p2, _ = integrate(
                    pair.model.constants, first, (local - first) / omega, omega, math.nan,
                    math.nan, p_in, p_out, MAX_STEP_ANGLE, 1.0 / self.sample_rate,
                    *pair.model.tables)
            else:
                alive1, alive2 = pair.model.alive(local)
                pair.p1 = p_out if alive1 else math.nan
                pair.p2 = p_out if alive2 else math.nan

    def _step(self, dt: float, omega: float, p_in: float, p_out: float) -> None:
        phi_end = self._phi + omega * dt
        self._admit_pairs(max(self._phi, phi_end))
        for k in list(self._pairs):
            pair = self._pairs[k]
            local = self._phi - self._phi_of(k)
            _, pair.p1, pair.p2, ok = integrate(
                pair.model.constants, local, dt, omega, pair.p1, pair.p2, p_in, p_out,
                MAX_STEP_ANGLE, dt, *pair.model.tables)
            if not ok:
                self._failures += 1
                self.status = f'Newton did not converge in {self._failures} steps'
            end_local = phi_end - self._phi_of(k)
            if end_local > pair.model.span[1]:
                del self._pairs[k]
        self._phi = phi_end

    def _sample(self) -> tuple[float, float, float, float, float, float]:
        """(angle, p1, p2, V1, V2, V) of the newest pair that has each cell."""
        p1 = p2 = v1 = v2 = v = math.nan
        for k in sorted(self._pairs, reverse=True):
            pair = self._pairs[k]
            local = self._phi - self._phi_of(k)
            a1, a2, both = pair.model.volumes(local)
            if math.isnan(p1) and not math.isnan(a1) and not math.isnan(pair.p1):
                p1, v1 = pair.p1, float(a1)
            if math.isnan(p2) and not math.isnan(a2) and not math.isnan(pair.p2):
                p2, v2 = pair.p2, float(a2)
            if math.isnan(v) and not math.isnan(both):
                v = float(both)
        return self._phi, p1, p2, v1, v2, v
