"""Fixed-step L-stable integration of one tooth pair's pressures (TR-BDF2, Newton, 2x2).

TR-BDF2 (gamma = 2 - sqrt 2): a trapezoidal stage to t + gamma h, then a BDF2 stage to t + h;
second order, L-stable and stiffly accurate, so steps far longer than the cells' sub-microsecond
time constants stay stable and land on the slow (quasi-static) solution. Each stage is solved by
Newton's method with the analytic 2x2 Jacobian of ``kernel.pressure_rates``. Steps never cross
a birth or death angle: the interval is split there and the topology switched.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import kernel as K
from igp_sim.core.jit import jit

GAMMA = 2.0 - math.sqrt(2.0)
_NEWTON_ITERATIONS = 30


@jit
def _solve_stage(c: np.ndarray, phi: float, omega: float, a: float, r1: float, r2: float,
                 p1: float, p2: float, alive1: bool, alive2: bool, p_in: float, p_out: float,
                 g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray, g_in2: np.ndarray
                 ) -> tuple[float, float, bool]:
    """Solve y = r + a f(phi, y) for y = (p1, p2) by damped Newton from the guess (p1, p2)."""
    for _ in range(_NEWTON_ITERATIONS):
        f1, f2, j11, j12, j21, j22 = K.pressure_rates(c, phi, p1, p2, omega, p_in, p_out,
                                                      alive1, alive2, g_out1, g_in1, g_out2,
                                                      g_in2)
        g1 = p1 - r1 - a * f1
        g2 = p2 - r2 - a * f2
        m11 = 1.0 - a * j11
        m12 = -a * j12
        m21 = -a * j21
        m22 = 1.0 - a * j22
        det = m11 * m22 - m12 * m21
        if det == 0.0 or not math.isfinite(det):
            return p1, p2, False
        d1 = (m22 * g1 - m12 * g2) / det
        d2 = (m11 * g2 - m21 * g1) / det
        p1 -= d1
        p2 -= d2
        scale = 1e-10 * (abs(p1) + abs(p2)) + 1e-6
        if abs(d1) + abs(d2) <= scale:
            return p1, p2, True
    return p1, p2, False


@jit
def trbdf2_step(c: np.ndarray, phi: float, h: float, omega: float, p1: float, p2: float,
                alive1: bool, alive2: bool, p_in: float, p_out: float, g_out1: np.ndarray,
                g_in1: np.ndarray, g_out2: np.ndarray, g_in2: np.ndarray
                ) -> tuple[float, float, bool]:
    """One TR-BDF2 step of h seconds from drive angle phi; returns (p1, p2, converged)."""
    f1, f2, _, _, _, _ = K.pressure_rates(c, phi, p1, p2, omega, p_in, p_out, alive1, alive2,
                                          g_out1, g_in1, g_out2, g_in2)
    a = 0.5 * GAMMA * h
    phi_g = phi + GAMMA * h * omega
    q1, q2, ok = _solve_stage(c, phi_g, omega, a, p1 + a * f1, p2 + a * f2, p1, p2, alive1,
                              alive2, p_in, p_out, g_out1, g_in1, g_out2, g_in2)
    if not ok:
        return p1, p2, False
    w = 1.0 / (GAMMA * (2.0 - GAMMA))
    v = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
    d = (1.0 - GAMMA) / (2.0 - GAMMA) * h
    r1 = w * q1 - v * p1
    r2 = w * q2 - v * p2
    return _solve_stage(c, phi + h * omega, omega, d, r1, r2, q1, q2, alive1, alive2, p_in,
                        p_out, g_out1, g_in1, g_out2, g_in2)


@jit
def integrate(c: np.ndarray, phi: float, duration: float, omega: float, p1: float, p2: float,
              p_in: float, p_out: float, max_step_angle: float, max_step_time: float,
              g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray, g_in2: np.ndarray
              ) -> tuple[float, float, float, bool]:
    """Advance one tooth pair for ``duration`` s at ``omega`` from local angle phi.

    A cell that comes into existence is born at the outlet pressure when the pair turns
    forward (or at the inlet pressure turning backward); a cell outside its life is NaN.
    Returns (phi, p1, p2, ok).
    """
    b1, d1 = c[K.C_BIRTH1], c[K.C_DEATH1]
    b2, d2 = c[K.C_BIRTH2], c[K.C_DEATH2]
    remaining = duration
    ok = True
    while remaining > 0.0:
        # time to the next event in the direction of travel
        dt = remaining
        if omega != 0.0:
            for e in (b1, d1, b2, d2):
                te = (e - phi) / omega
                if te > 1e-15 and te < dt:
                    dt = te
        mid = phi + 0.5 * dt * omega
        alive1 = b1 <= mid <= d1
        alive2 = b2 <= mid <= d2
        born = p_out if omega >= 0.0 else p_in
        if alive1:
            if math.isnan(p1):
                p1 = born
        else:
            p1 = math.nan
        if alive2:
            if math.isnan(p2):
                p2 = born
        else:
            p2 = math.nan
        if alive1 or alive2:
            n = 1
            if omega != 0.0:
                n = max(n, int(math.ceil(abs(dt * omega) / max_step_angle - 1e-9)))
            n = max(n, int(math.ceil(dt / max_step_time - 1e-9)))
            h = dt / n
            x1 = p1 if alive1 else 0.0
            x2 = p2 if alive2 else 0.0
            for i in range(n):
                y1, y2, conv = trbdf2_step(c, phi + i * h * omega, h, omega, x1, x2, alive1,
                                           alive2, p_in, p_out, g_out1, g_in1, g_out2, g_in2)
                if not conv:  # retry the step as 8 smaller ones before giving up
                    y1, y2 = x1, x2
                    conv = True
                    for j in range(8):
                        y1, y2, sub = trbdf2_step(c, phi + (i + j / 8.0) * h * omega, h / 8.0,
                                                  omega, y1, y2, alive1, alive2, p_in, p_out,
                                                  g_out1, g_in1, g_out2, g_in2)
                        conv = conv and sub
                    ok = ok and conv
                x1, x2 = _floor(c, y1), _floor(c, y2)
            if alive1:
                p1 = x1
            if alive2:
                p2 = x2
        phi += dt * omega
        remaining -= dt
    return phi, p1, p2, ok


@jit
def _floor(c: np.ndarray, p: float) -> float:
    """Hold the absolute pressure at the cavitation floor when free air is modelled."""
    if c[K.C_AIR_FRACTION] > 0.0:
        low = c[K.C_P_FLOOR] - c[K.C_P_ATM]
        if p < low:
            return low
    return p
