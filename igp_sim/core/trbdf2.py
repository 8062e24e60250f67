"""One implicit step of a tooth pair's pressures: TR-BDF2 and backward Euler, Newton on 2x2.

TR-BDF2 (gamma = 2 - sqrt 2): a trapezoidal stage to t + gamma h, then a BDF2 stage to t + h;
second order, L-stable and stiffly accurate, so steps far longer than the cells'
sub-microsecond time constants stay stable and land on the slow (quasi-static) solution. Both
stages solve y = r + d h f(y) (d = gamma/2) by Newton's method with the analytic 2x2 Jacobian
of ``kernel``; the flow areas and volumes of a stage are evaluated once
(``kernel.cell_geometry``), the iterations only re-evaluate the orifice flows. The rates at
the stage points come from the stage equations themselves (no extra evaluation), and give the
embedded third-order error estimate of Hosea and Shampine (1996), filtered through
(I - d h J)^-1 for the stiff components (``trbdf2_step``).

A birth or a switch of flow paths leaves the state far from the slow solution (a newborn cell
at the port pressure, a cell suddenly opened to a port): one backward Euler step
(``euler_step``: L-stable, no ringing) crosses that layer. Newton is damped (a correction that
raises the residual is halved: the orifice law q ~ sqrt(dp) overshoots the port pressure) and
stops early when its quadratic error bound is below tolerance (``solve_stage``).

Which steps to take (their lengths, events, the error control) is the pair stepper's
(``stepping``); this module takes one step where it is told to.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import kernel as K
from igp_sim.core.bundles import Inputs, PairModel
from igp_sim.core.jit import jit

__all__ = ['euler_step', 'inside', 'solve_stage', 'trbdf2_step']

GAMMA = 2.0 - math.sqrt(2.0)
#: implicit weight of both stages: y = r + D h f(y)
D = 0.5 * GAMMA
_W = 1.0 / (GAMMA * (2.0 - GAMMA))
_V = (1.0 - GAMMA) ** 2 / (GAMMA * (2.0 - GAMMA))
#: error estimate y(3rd order) - y(TR-BDF2) = h (E0 f0 + E1 f_gamma + E2 f1)
E0 = (1.0 - math.sqrt(2.0)) / 3.0
E1 = 1.0 / 3.0
E2 = -2.0 * D / 3.0

#: Newton iterations before a stage counts as failed (the step is then retried shorter).
NEWTON_ITERATIONS = 12
#: Halvings of a Newton correction that did not reduce the residual enough, per stage.
NEWTON_HALVINGS = 4
#: A correction is halved unless the residual falls below this fraction of the last one:
#: across a port pressure the orifice law q ~ sqrt(dp) makes Newton jump from dp to about
#: -dp, with a residual that hardly falls (this stalled the stream at rest), while a
#: converging iteration cuts it by far more.
NEWTON_DECREASE = 0.9
#: The same for the backward Euler layer step (one per birth or switch; it must not fail).
LAYER_ITERATIONS = 60
LAYER_HALVINGS = 40
#: Safety factor on Newton's quadratic error estimate d^2 / (4 dp) (0: always iterate until
#: the correction is below tolerance).
NEWTON_BEND = 1.0
#: Newton stops when each correction is below NEWTON_FRACTION of the error tolerance.
NEWTON_FRACTION = 0.3
#: Stage angles stay this far inside the topology interval, rad (see ``inside``).
EVENT_GUARD = 1e-12

_jit.register(__name__)


@jit(inline=True)
def inside(phi: float, lo: float, hi: float) -> float:
    """Phi moved strictly inside [lo, hi] by EVENT_GUARD.

    The kernel's topology tests (e.g. ``phi < birth2``) are exact at an event angle, so a stage
    that lands on the event would see the next interval's flow paths with this interval's
    cells (at a V2 birth: V1 sealed for one stage). The guard keeps every stage in the
    topology of the interval it integrates.

    Parameters
    ----------
    phi : float
        Local drive angle of the stage, rad.
    lo : float
        Event angle at the start of the topology interval, rad (-inf if none).
    hi : float
        Event angle at its end, rad (+inf if none).
    """
    if hi - lo > 4.0 * EVENT_GUARD:
        if phi < lo + EVENT_GUARD:
            return lo + EVENT_GUARD
        if phi > hi - EVENT_GUARD:
            return hi - EVENT_GUARD
    return phi


@jit(inline=True)
def solve_stage(c: np.ndarray, geo: tuple[float, float, float, float, float, float, float,
                                          float, float],
                a: float, r1: float, r2: float, y1: float, y2: float, alive1: bool,
                alive2: bool, p_in: float, p_out: float, tol1: float, tol2: float,
                iterations: int, halvings: int
                ) -> tuple[float, float, float, float, float, float, bool]:
    """Solve y = r + a f(y) by damped Newton from the guess y.

    Compiled on its own, not inlined into its two callers: that halves what numba types and
    inlines for the stepper (a cold start compiles about a quarter less), at the cost of a
    call per stage.

    A correction that increases the residual is halved (up to ``halvings`` times per solve):
    the orifice law q ~ sqrt(dp) makes plain Newton overshoot the port pressure when a cell
    starts far from it. Returns (y1, y2, j11, j12, j21, j22, converged) after at most
    ``iterations`` iterations, with the Jacobian (1/s) of the last one.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    geo : tuple of float
        ``kernel.cell_geometry`` at the stage's angle.
    a : float
        Implicit weight of the stage, s (``D h``, or h for backward Euler).
    r1 : float
        Explicit part of V1's stage equation, Pa.
    r2 : float
        The same for V2, Pa.
    y1 : float
        Newton's first guess of V1's pressure, Pa.
    y2 : float
        The same for V2, Pa.
    alive1 : bool
        Whether V1 exists in this stage's topology.
    alive2 : bool
        Whether V2 exists.
    p_in : float
        Inlet port pressure, Pa.
    p_out : float
        Outlet port pressure, Pa.
    tol1 : float
        Newton's tolerance on V1's correction, Pa.
    tol2 : float
        The same for V2, Pa.
    iterations : int
        Largest number of Newton iterations.
    halvings : int
        Largest number of halved corrections.
    """
    j11 = j12 = j21 = j22 = 0.0
    d1 = d2 = 0.0
    last = math.inf
    quadratic = NEWTON_BEND > 0.0 and c[K.C_AIR_FRACTION] <= 0.0  # else beta(p) bends too
    dpt = c[K.C_TRANSITION]
    for _ in range(iterations):
        f1, f2, j11, j12, j21, j22 = K.geometry_rates(c, geo, y1, y2, p_in, p_out, alive1,
                                                      alive2)
        g1 = y1 - r1 - a * f1
        g2 = y2 - r2 - a * f2
        residual = abs(g1) * tol2 + abs(g2) * tol1  # |g1|/tol1 + |g2|/tol2, times tol1 tol2
        if residual > NEWTON_DECREASE * last and halvings > 0:
            d1 *= 0.5  # back to the middle of the last correction
            d2 *= 0.5
            y1 += d1
            y2 += d2
            halvings -= 1
            continue
        last = residual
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
        if quadratic:
            # Newton's error after this correction d is about d^2 / (4 dp) for the orifice
            # law (q'' / q' = -1 / (2 dp)), dp the pressure difference across the most bent
            # open orifice; accept without another evaluation when that is below tolerance
            # and no orifice changes sign (its law is not smooth there)
            step = abs(d1) + abs(d2)
            bend = _orifice_distance(geo, y1, y2, p_in, p_out, alive1, alive2, dpt)
            if step < bend and NEWTON_BEND * step * step <= bend * min(tol1, tol2):
                return y1, y2, j11, j12, j21, j22, True
    return y1, y2, j11, j12, j21, j22, False


@jit(inline=True)
def _orifice_distance(geo: tuple[float, float, float, float, float, float, float, float,
                                 float],
                      y1: float, y2: float, p_in: float, p_out: float, alive1: bool,
                      alive2: bool, dpt: float) -> float:
    """Smallest |dp| (Pa, at least the transition pressure dpt) over the open orifices.

    Parameters
    ----------
    geo : tuple of float
        ``kernel.cell_geometry`` at the stage's angle (its first five: the flow areas).
    y1 : float
        V1's pressure, Pa.
    y2 : float
        V2's pressure, Pa.
    p_in : float
        Inlet port pressure, Pa.
    p_out : float
        Outlet port pressure, Pa.
    alive1 : bool
        Whether V1 exists.
    alive2 : bool
        Whether V2 exists.
    dpt : float
        Transition pressure of the orifice law, Pa (``kernel.C_TRANSITION``).
    """
    a1o, a1i, a12, a2o, a2i = geo[0], geo[1], geo[2], geo[3], geo[4]
    d = math.inf
    if alive1:
        if a1o > 0.0:
            d = min(d, abs(y1 - p_out))
        if a1i > 0.0:
            d = min(d, abs(y1 - p_in))
    if alive2:
        if a2o > 0.0:
            d = min(d, abs(y2 - p_out))
        if a2i > 0.0:
            d = min(d, abs(y2 - p_in))
    if a12 > 0.0:
        d = min(d, abs(y1 - y2))
    return max(d, dpt)


@jit(inline=True)
def trbdf2_step(model: PairModel, phi: float, h: float, inputs: Inputs, y1: float,
                y2: float, f1: float, f2: float, alive1: bool, alive2: bool, lo: float,
                hi: float, tol1: float, tol2: float
                ) -> tuple[float, float, float, float, float, bool]:
    """One TR-BDF2 step of h s from drive angle phi, state y with rates f.

    Returns (y1, y2, f1, f2, err, ok): the new state, its rates, the error estimate in units
    of the tolerance and whether both Newton solves converged.

    Parameters
    ----------
    model : PairModel
        The pair's model.
    phi : float
        Local drive angle at the start of the step, rad.
    h : float
        Length of the step, s.
    inputs : Inputs
        Speed and port pressures over the step.
    y1 : float
        V1's pressure at the start, Pa (0 for a dead cell).
    y2 : float
        V2's pressure at the start, Pa.
    f1 : float
        dp1/dt at the start, Pa/s (0 for a dead cell).
    f2 : float
        dp2/dt at the start, Pa/s.
    alive1 : bool
        Whether V1 exists in the step's topology interval.
    alive2 : bool
        Whether V2 exists.
    lo : float
        Start of the topology interval, rad (stage angles stay inside it: ``inside``).
    hi : float
        Its end, rad.
    tol1 : float
        Local error tolerance of V1, Pa (any for a dead cell).
    tol2 : float
        The same for V2, Pa.
    """
    c = model.c
    omega = inputs.omega
    a = D * h
    n1 = NEWTON_FRACTION * tol1
    n2 = NEWTON_FRACTION * tol2
    q1 = q2 = fg1 = fg2 = z1 = z2 = j11 = j12 = j21 = j22 = 0.0
    r1 = r2 = 0.0
    for stage in range(2):  # one loop, so the Newton code is compiled once
        if stage == 0:
            # trapezoidal stage to phi + gamma h omega; Euler predictor
            at = phi + GAMMA * h * omega
            r1 = y1 + a * f1
            r2 = y2 + a * f2
            x1 = y1 + GAMMA * h * f1
            x2 = y2 + GAMMA * h * f2
        else:
            # BDF2 stage to phi + h omega; Euler predictor from the stage point
            at = phi + h * omega
            r1 = _W * q1 - _V * y1
            r2 = _W * q2 - _V * y2
            x1 = q1 + (1.0 - GAMMA) * h * fg1
            x2 = q2 + (1.0 - GAMMA) * h * fg2
        geo = K.cell_geometry(c, inside(at, lo, hi), omega, alive1, alive2, model.g_out1,
                              model.g_in1, model.g_out2, model.g_in2)
        x1, x2, j11, j12, j21, j22, ok = solve_stage(c, geo, a, r1, r2, x1, x2, alive1,
                                                     alive2, inputs.p_in, inputs.p_out, n1,
                                                     n2, NEWTON_ITERATIONS, NEWTON_HALVINGS)
        if not ok:
            return y1, y2, f1, f2, math.inf, False
        if stage == 0:
            q1 = x1
            q2 = x2
            fg1 = (q1 - y1) / a - f1  # rates at the stage point, from its equation
            fg2 = (q2 - y2) / a - f2
        else:
            z1 = x1
            z2 = x2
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


@jit
def euler_step(model: PairModel, phi: float, h: float, inputs: Inputs, y1: float, y2: float,
               alive1: bool, alive2: bool, lo: float, hi: float, tol1: float, tol2: float
               ) -> tuple[float, float, float, float, bool]:
    """One backward Euler step (L-stable, first order): the layer step after a birth or a
    topology switch, where the state is far from the slow solution and the TR stage of
    TR-BDF2 would ring. Returns (y1, y2, f1, f2, converged).

    Parameters
    ----------
    model : PairModel
        The pair's model.
    phi : float
        Local drive angle at the start of the step, rad.
    h : float
        Length of the step, s.
    inputs : Inputs
        Speed and port pressures over the step.
    y1 : float
        V1's pressure at the start, Pa (0 for a dead cell).
    y2 : float
        V2's pressure at the start, Pa.
    alive1 : bool
        Whether V1 exists in the step's topology interval.
    alive2 : bool
        Whether V2 exists.
    lo : float
        Start of the topology interval, rad.
    hi : float
        Its end, rad.
    tol1 : float
        Local error tolerance of V1, Pa.
    tol2 : float
        The same for V2, Pa.
    """
    geo = K.cell_geometry(model.c, inside(phi + h * inputs.omega, lo, hi), inputs.omega,
                          alive1, alive2, model.g_out1, model.g_in1, model.g_out2,
                          model.g_in2)
    z1, z2, _, _, _, _, ok = solve_stage(model.c, geo, h, y1, y2, y1, y2, alive1, alive2,
                                         inputs.p_in, inputs.p_out, NEWTON_FRACTION * tol1,
                                         NEWTON_FRACTION * tol2, LAYER_ITERATIONS,
                                         LAYER_HALVINGS)
    return z1, z2, (z1 - y1) / h, (z2 - y2) / h, ok
