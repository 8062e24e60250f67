"""Whole-cycle runs: every cell of one tooth pair over its whole life at constant inputs.

The reference solution: scipy's Radau (implicit, order 5) with the analytic Jacobian of
``kernel.pressure_rates``, restarted at every birth and death (where the topology switches).
Integrated in drive angle: dp/dphi = (dp/dt) / omega.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

from igp_sim.core import kernel as K
from igp_sim.core.pressure import PressureModel


@dataclasses.dataclass(frozen=True)
class CycleResult:
    """One tooth pair's cells over their lives. phi in rad; p Pa gauge; V m^3 (NaN = no cell)."""

    model: PressureModel
    speed: float
    inlet_pressure: float
    outlet_pressure: float
    phi: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    V1: np.ndarray
    V2: np.ndarray
    V: np.ndarray
    solver_steps: int

    def peak(self, name: str) -> tuple[float, float, float]:
        """(peak, angle of the peak, minimum) of p1 or p2, Pa and rad."""
        p = getattr(self, name)
        ok = ~np.isnan(p)
        i = int(np.argmax(np.where(ok, p, -np.inf)))
        return float(p[i]), float(self.phi[i]), float(np.nanmin(p))


def simulate_cycle(model: PressureModel, speed: float | None = None,
                   inlet_pressure: float | None = None, outlet_pressure: float | None = None,
                   rtol: float = 1e-8, atol: float = 1e-2, points: int = 4001,
                   angles: np.ndarray | None = None) -> CycleResult:
    """Integrate the cells of one tooth pair from the first birth to the last death.

    Inputs default to the model's parameters. Cells are born at the pressure of the chamber
    they are cut from (the outlet). Samples: ``points`` angles spread over the span (or the
    local drive angles ``angles``, rad, inside it) plus the birth and death angles themselves.
    """
    prm = model.params
    omega = prm.speed if speed is None else float(speed)
    p_in = prm.inlet_pressure if inlet_pressure is None else float(inlet_pressure)
    p_out = prm.outlet_pressure if outlet_pressure is None else float(outlet_pressure)
    if not omega > 0 or not math.isfinite(omega):
        raise ValueError(f'speed must be positive and finite for a cycle run, got {omega!r} rad/s')
    start, end = model.span
    events = model.events
    spread = np.linspace(start, end, points) if angles is None else np.asarray(angles, float)
    grid = np.union1d(spread, np.asarray(events))
    p = np.full((2, len(grid)), np.nan)
    state = np.array([np.nan, np.nan])
    (b1, d1), (b2, d2) = model.life1, model.life2
    steps = 0
    for lo, hi in zip(events[:-1], events[1:]):
        alive = (b1 <= lo < d1, b2 <= lo < d2)
        for i, (born, is_alive) in enumerate(((b1, alive[0]), (b2, alive[1]))):
            if is_alive and born == lo:
                state[i] = p_out

        # the topology of this interval holds on its ends too (the kernel switches flow paths
        # exactly at the event angles)
        inner = (lo + 1e-12 * (hi - lo), hi - 1e-12 * (hi - lo))

        def rhs(phi: float, y: np.ndarray, _alive: tuple[bool, bool] = alive,
                _in: tuple[float, float] = inner) -> np.ndarray:
            phi = min(max(phi, _in[0]), _in[1])
            return _rates(model, phi, y, omega, p_in, p_out, _alive) / omega

        def jac(phi: float, y: np.ndarray, _alive: tuple[bool, bool] = alive,
                _in: tuple[float, float] = inner) -> np.ndarray:
            phi = min(max(phi, _in[0]), _in[1])
            return _jacobian(model, phi, y, omega, p_in, p_out, _alive) / omega

        y0 = np.where(np.isnan(state), 0.0, state)
        sol = solve_ivp(rhs, (lo, hi), y0, method='Radau', jac=jac, rtol=rtol, atol=atol,
                        dense_output=True)
        if not sol.success:
            raise RuntimeError(f'Radau failed on [{lo:.5f}, {hi:.5f}] rad: {sol.message}')
        steps += len(sol.t) - 1
        inside = (grid >= lo) & (grid <= hi)
        values = sol.sol(grid[inside])
        for i in range(2):
            if alive[i]:
                p[i, inside] = values[i]
        state = np.array([sol.y[i, -1] if alive[i] else np.nan for i in range(2)])
    v1, v2, v = model.volumes(grid)
    p[0, np.isnan(v1)] = np.nan
    p[1, np.isnan(v2)] = np.nan
    return CycleResult(model, omega, p_in, p_out, grid, p[0], p[1], v1, v2, v, steps)


def _rates(model: PressureModel, phi: float, y: np.ndarray, omega: float, p_in: float,
           p_out: float, alive: tuple[bool, bool]) -> np.ndarray:
    f1, f2, *_ = K.pressure_rates(model.constants, phi, y[0], y[1], omega, p_in, p_out,
                                  alive[0], alive[1], *model.tables)
    return np.array([f1, f2])


def _jacobian(model: PressureModel, phi: float, y: np.ndarray, omega: float, p_in: float,
              p_out: float, alive: tuple[bool, bool]) -> np.ndarray:
    _, _, j11, j12, j21, j22 = K.pressure_rates(model.constants, phi, y[0], y[1], omega, p_in,
                                                p_out, alive[0], alive[1], *model.tables)
    return np.array([[j11, j12], [j21, j22]])
