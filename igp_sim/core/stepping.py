"""Adaptive L-stable integration of one tooth pair's pressures (TR-BDF2, Newton on 2x2).

TR-BDF2 (gamma = 2 - sqrt 2): a trapezoidal stage to t + gamma h, then a BDF2 stage to t + h;
second order, L-stable and stiffly accurate, so steps far longer than the cells'
sub-microsecond time constants stay stable and land on the slow (quasi-static) solution. Both
stages solve y = r + d h f(y) (d = gamma/2) by Newton's method with the analytic 2x2 Jacobian
of ``kernel``; the flow areas and volumes of a stage are evaluated once
(``kernel.cell_geometry``), the iterations only re-evaluate the orifice flows. The rates at
the stage points come from the stage equations themselves (no extra evaluation), and give the
embedded third-order error estimate of Hosea and Shampine (1996), filtered through
(I - d h J)^-1 for the stiff components.

``advance_pair`` moves one pair across one sample interval: it splits the interval at the
cells' births and deaths (the topology switches there; stage angles are kept strictly inside
the current topology interval), and covers each piece with steps chosen by the error estimate
and landed exactly on the piece's end. The step suggestion is part of the pair's state, so the
result depends only on the inputs, never on how the caller groups samples.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import kernel as K
from igp_sim.core.jit import jit

GAMMA = 2.0 - math.sqrt(2.0)
#: implicit weight of both stages: y = r + D h f(y)
D = 0.5 * GAMMA
_W = 1.0 / (GAMMA * (2.0 - GAMMA))
_V = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
#: error estimate y(3rd order) - y(TR-BDF2) = h (E0 f0 + E1 f_gamma + E2 f1)
E0 = (1.0 - math.sqrt(2.0)) / 3.0
E1 = 1.0 / 3.0
E2 = -2.0 * D / 3.0

# --- layout of one pair's state vector ----------------------------------------------------------
S_P1 = 0  # gauge pressure of V1, Pa (NaN: no cell)
S_P2 = 1  # gauge pressure of V2, Pa
S_STEP = 2  # suggested step, rad of drive angle (0: none yet)
S_F1 = 3  # dp1/dt at the state, Pa/s (valid while S_FVALID == 1)
S_F2 = 4
S_FVALID = 5  # 1.0 if S_F1, S_F2 belong to the current state, topology and inputs
S_TOPOLOGY = 6  # alive1 + 2 alive2 the state was last advanced with (-1: a cell just born)
S_SIZE = 7

#: Newton iterations before a stage counts as failed (the step is then retried shorter).
NEWTON_ITERATIONS = 12
#: Newton stops when each correction is below NEWTON_FRACTION of the error tolerance.
NEWTON_FRACTION = 0.3
#: Stage angles stay this far inside the topology interval, rad (see ``_inside``).
EVENT_GUARD = 1e-12
#: The backward Euler step across the fast layer after a birth or a topology switch, rad.
LAYER_STEP_ANGLE = 1e-4
#: First TR-BDF2 step after the layer step, rad of drive angle (the controller grows it).
FIRST_STEP_ANGLE = 2e-4
#: Shortest step the controller may take, s; below it a step is accepted as it is.
MIN_STEP_TIME = 1e-10
_GROW = 4.0
_SHRINK = 0.2
_SAFETY = 0.8


@jit(inline=True)
def _inside(phi: float, lo: float, hi: float) -> float:
    """Phi moved strictly inside [lo, hi] by EVENT_GUARD.

    The kernel's topology tests (e.g. ``phi < birth2``) are exact at an event angle, so a stage
    that lands on the event would see the next interval's flow paths with this interval's
    cells (at a V2 birth: V1 sealed for one stage). The guard keeps every stage in the
    topology of the interval it integrates.
    """
    if hi - lo > 4.0 * EVENT_GUARD:
        if phi < lo + EVENT_GUARD:
            return lo + EVENT_GUARD
        if phi > hi - EVENT_GUARD:
            return hi - EVENT_GUARD
    return phi


@jit(inline=True)
def _solve_stage(c: np.ndarray, geo: tuple[float, float, float, float, float, float, float,
                                           float, float],
                 a: float, r1: float, r2: float, y1: float, y2: float, alive1: bool,
                 alive2: bool, p_in: float, p_out: float, tol1: float, tol2: float
                 ) -> tuple[float, float, float, float, float, float, bool]:
    """Solve y = r + a f(y) by Newton from the guess y; tolerances tol1, tol2 in Pa.

    Returns (y1, y2, j11, j12, j21, j22, converged) with the Jacobian (1/s) of the last
    iteration.
    """
    j11 = j12 = j21 = j22 = 0.0
    for _ in range(NEWTON_ITERATIONS):
        f1, f2, j11, j12, j21, j22 = K.geometry_rates(c, geo, y1, y2, p_in, p_out, alive1,
                                                      alive2)
        g1 = y1 - r1 - a * f1
        g2 = y2 - r2 - a * f2
        m11 = 1.0 - a * j11
        m12 = -a * j12
        m21 = -a * j21
        m22 = 1.0 - a * j22
        det = m11 * m22 - m12 * m21
        if det == 0.0 or not math.isfinite(det):
            return y1, y2, j11, j12, j21, j22, False
        inv = 1.0 / det
        d1 = (m22 * g1 - m12 * g2) * inv
        d2 = (m11 * g2 - m21 * g1) * inv
        y1 -= d1
        y2 -= d2
        if abs(d1) <= tol1 and abs(d2) <= tol2:
            return y1, y2, j11, j12, j21, j22, True
    return y1, y2, j11, j12, j21, j22, False


@jit
def trbdf2_step(c: np.ndarray, phi: float, h: float, omega: float, y1: float, y2: float,
                f1: float, f2: float, alive1: bool, alive2: bool, p_in: float, p_out: float,
                lo: float, hi: float, tol1: float, tol2: float, g_out1: np.ndarray,
                g_in1: np.ndarray, g_out2: np.ndarray, g_in2: np.ndarray
                ) -> tuple[float, float, float, float, float, bool]:
    """One TR-BDF2 step of h s from drive angle phi, state y with rates f (Pa, Pa/s).

    [lo, hi] is the topology interval (rad); tol1, tol2 the local error tolerances (Pa) of
    the two cells (a dead cell: y = f = 0, any tolerance). Returns (y1, y2, f1, f2, err, ok):
    the new state, its rates, the error estimate in units of the tolerance and whether both
    Newton solves converged.
    """
    a = D * h
    n1 = NEWTON_FRACTION * tol1
    n2 = NEWTON_FRACTION * tol2
    # trapezoidal stage to phi + gamma h omega; Euler predictor
    geo = K.cell_geometry(c, _inside(phi + GAMMA * h * omega, lo, hi), omega, alive1, alive2,
                          g_out1, g_in1, g_out2, g_in2)
    q1, q2, _, _, _, _, ok = _solve_stage(c, geo, a, y1 + a * f1, y2 + a * f2,
                                          y1 + GAMMA * h * f1, y2 + GAMMA * h * f2, alive1,
                                          alive2, p_in, p_out, n1, n2)
    if not ok:
        return y1, y2, f1, f2, math.inf, False
    fg1 = (q1 - y1) / a - f1
    fg2 = (q2 - y2) / a - f2
    # BDF2 stage to phi + h omega; Euler predictor from the stage point
    r1 = _W * q1 - _V * y1
    r2 = _W * q2 - _V * y2
    geo = K.cell_geometry(c, _inside(phi + h * omega, lo, hi), omega, alive1, alive2,
                          g_out1, g_in1, g_out2, g_in2)
    z1, z2, j11, j12, j21, j22, ok = _solve_stage(
        c, geo, a, r1, r2, q1 + (1.0 - GAMMA) * h * fg1, q2 + (1.0 - GAMMA) * h * fg2,
        alive1, alive2, p_in, p_out, n1, n2)
    if not ok:
        return y1, y2, f1, f2, math.inf, False
    e1 = (z1 - r1) / a  # rates at the new state, from the stage equation
    e2 = (z2 - r2) / a
    # embedded estimate, filtered by (I - a J)^-1
    s1 = h * (E0 * f1 + E1 * fg1 + E2 * e1)
    s2 = h * (E0 * f2 + E1 * fg2 + E2 * e2)
    m11 = 1.0 - a * j11
    m12 = -a * j12
    m21 = -a * j21
    m22 = 1.0 - a * j22
    det = m11 * m22 - m12 * m21
    err1 = (m22 * s1 - m12 * s2) / det
    err2 = (m11 * s2 - m21 * s1) / det
    err = 0.0
    if alive1:
        err = abs(err1) / tol1
    if alive2:
        err = max(err, abs(err2) / tol2)
    return z1, z2, e1, e2, err, True


@jit(inline=True)
def _root(err: float) -> float:
    """About err^(1/3), the step-size controller's exponent for a local error of order h^3
    (one Newton step for the cube root from err^(1/4); within 15 % for err in [0.01, 60],
    which is all the clamped controller needs, and no pow).
    """
    y = math.sqrt(math.sqrt(err))
    return (2.0 * y + err / (y * y)) * (1.0 / 3.0)


@jit(inline=True)
def _floor(c: np.ndarray, p: float) -> float:
    """Hold the absolute pressure at the cavitation floor when free air is modelled."""
    if c[K.C_AIR_FRACTION] > 0.0:
        low = c[K.C_P_FLOOR] - c[K.C_P_ATM]
        if p < low:
            return low
    return p


@jit
def euler_step(c: np.ndarray, phi: float, h: float, omega: float, y1: float, y2: float,
               alive1: bool, alive2: bool, p_in: float, p_out: float, lo: float, hi: float,
               tol1: float, tol2: float, g_out1: np.ndarray, g_in1: np.ndarray,
               g_out2: np.ndarray, g_in2: np.ndarray
               ) -> tuple[float, float, float, float, bool]:
    """One backward Euler step (L-stable, first order): the layer step after a birth or a
    topology switch, where the state is far from the slow solution and the TR stage of
    TR-BDF2 would ring. Returns (y1, y2, f1, f2, converged).
    """
    geo = K.cell_geometry(c, _inside(phi + h * omega, lo, hi), omega, alive1, alive2,
                          g_out1, g_in1, g_out2, g_in2)
    z1, z2, _, _, _, _, ok = _solve_stage(c, geo, h, y1, y2, y1, y2, alive1, alive2, p_in,
                                          p_out, NEWTON_FRACTION * tol1,
                                          NEWTON_FRACTION * tol2)
    return z1, z2, (z1 - y1) / h, (z2 - y2) / h, ok


@jit
def advance_pair(c: np.ndarray, g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray,
                 g_in2: np.ndarray, st: np.ndarray, phi: float, duration: float,
                 omega: float, p_in: float, p_out: float, rtol: float, p_ref: float,
                 max_step_angle: float) -> tuple[int, int]:
    """Advance one tooth pair (state ``st``, layout S_*) for ``duration`` s at ``omega``
    (rad/s) from its local drive angle phi (rad), with port pressures p_in, p_out (Pa).

    A cell that comes into existence is born at the outlet pressure turning forward (at the
    inlet pressure turning backward); a cell outside its life is NaN. Local error per step
    <= rtol (|p| + p_ref) (Pa); steps <= max_step_angle (rad). Returns (births, failures):
    bit 0/1 of births set if V1/V2 was born, and the number of steps accepted without
    Newton convergence.
    """
    b1 = c[K.C_BIRTH1]
    d1 = c[K.C_DEATH1]
    b2 = c[K.C_BIRTH2]
    d2 = c[K.C_DEATH2]
    born = p_out if omega >= 0.0 else p_in
    speed = abs(omega)
    births = 0
    failures = 0
    remaining = duration
    while remaining > 0.0:
        # the piece up to the next event in the direction of travel
        piece = remaining
        if omega != 0.0:
            for e in (b1, d1, b2, d2):
                te = (e - phi) / omega
                if te > 1e-15 and te < piece:
                    piece = te
        mid = phi + 0.5 * piece * omega
        alive1 = b1 <= mid <= d1
        alive2 = b2 <= mid <= d2
        lo = -math.inf
        hi = math.inf
        for e in (b1, d1, b2, d2):
            if e <= mid and e > lo:
                lo = e
            if e > mid and e < hi:
                hi = e
        topology = (1.0 if alive1 else 0.0) + (2.0 if alive2 else 0.0)
        if alive1:
            if math.isnan(st[S_P1]):
                st[S_P1] = born
                births |= 1
                st[S_TOPOLOGY] = -1.0
        else:
            st[S_P1] = math.nan
        if alive2:
            if math.isnan(st[S_P2]):
                st[S_P2] = born
                births |= 2
                st[S_TOPOLOGY] = -1.0
        else:
            st[S_P2] = math.nan
        if alive1 or alive2:
            y1 = st[S_P1] if alive1 else 0.0
            y2 = st[S_P2] if alive2 else 0.0
            left = piece
            if st[S_TOPOLOGY] != topology:
                # a birth or a switch of flow paths: a fast layer, crossed by one short
                # backward Euler step, then short steps for the controller to grow
                h = min(left, LAYER_STEP_ANGLE / speed) if speed > 0.0 else left
                while True:
                    z1, z2, f1, f2, ok = euler_step(
                        c, phi, h, omega, y1, y2, alive1, alive2, p_in, p_out, lo, hi,
                        rtol * (abs(y1) + p_ref), rtol * (abs(y2) + p_ref), g_out1, g_in1,
                        g_out2, g_in2)
                    if ok or h <= MIN_STEP_TIME:
                        break
                    h *= _SHRINK
                if not ok:
                    failures += 1
                y1 = _floor(c, z1)
                y2 = _floor(c, z2)
                phi += h * omega
                left -= h
                st[S_STEP] = min(FIRST_STEP_ANGLE, max_step_angle)
            elif st[S_FVALID] != 1.0:
                f1, f2, _, _, _, _ = K.pressure_rates(c, _inside(phi, lo, hi), y1, y2, omega,
                                                      p_in, p_out, alive1, alive2, g_out1,
                                                      g_in1, g_out2, g_in2)
            else:
                f1 = st[S_F1]
                f2 = st[S_F2]
            h_try = math.inf
            while left > 0.0:
                # step suggestion in time; spread evenly so the last step lands on the end
                suggest = st[S_STEP] / speed if speed > 0.0 and st[S_STEP] > 0.0 else left
                h = min(suggest, h_try, max_step_angle / speed if speed > 0.0 else left)
                h = left / math.ceil(left / h) if h < left else left
                tol1 = rtol * (abs(y1) + p_ref)
                tol2 = rtol * (abs(y2) + p_ref)
                z1, z2, e1, e2, err, ok = trbdf2_step(c, phi, h, omega, y1, y2, f1, f2, alive1,
                                                      alive2, p_in, p_out, lo, hi, tol1, tol2,
                                                      g_out1, g_in1, g_out2, g_in2)
                if (not ok or err > 1.0) and h > MIN_STEP_TIME:
                    fac = _SHRINK if not ok else max(_SHRINK, _SAFETY / _root(err))
                    h_try = h * fac
                    if speed > 0.0:
                        st[S_STEP] = h_try * speed
                    continue
                if not ok:
                    failures += 1
                fac = _GROW if err <= 0.0 else min(_GROW, max(_SHRINK, _SAFETY / _root(err)))
                if speed > 0.0:
                    # a step shortened to land on the end says nothing against the suggestion
                    grown = h * fac * speed
                    if fac >= 1.0 and h < suggest:
                        grown = max(grown, st[S_STEP])
                    st[S_STEP] = min(grown, max_step_angle)
                h_try = math.inf
                y1 = _floor(c, z1)
                y2 = _floor(c, z2)
                f1 = e1
                f2 = e2
                phi += h * omega
                left -= h
            if alive1:
                st[S_P1] = y1
            if alive2:
                st[S_P2] = y2
            st[S_F1] = f1
            st[S_F2] = f2
            st[S_FVALID] = 1.0
            st[S_TOPOLOGY] = topology
        else:
            phi += piece * omega
            st[S_TOPOLOGY] = 0.0
        remaining -= piece
    return births, failures
