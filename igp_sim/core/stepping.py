"""The adaptive stepper of one tooth pair's pressures: which steps to take, and reading them.

Each step is an implicit one of ``trbdf2`` (TR-BDF2, second order and L-stable, or backward
Euler across a fast layer); a birth or a switch of flow paths leaves the state far from the
slow solution (a newborn cell at the port pressure, a cell suddenly opened to a port): one
backward Euler step crosses that layer, then TR-BDF2 resumes with short steps that the error
controller grows.

``advance_pair`` steps one pair until its state reaches (or passes) the next sample time:
steps are chosen by the error estimate alone, not by the sample grid. They end exactly on the
cells' births and deaths (the topology switches there; stage angles are kept strictly inside
the current topology interval) and on the kinks of the groove areas (``area_kinks``). A
sample inside the last step is read from its cubic Hermite interpolant (``sample_pair``), or,
inside the backward Euler layer step of a birth or a switch, from that step taken to the
sample (``layer_sample``: the layer is far shorter than its step, and a line across it would
show it spread over the step); the step may reach past the sample, and is cut back to it
(``truncate_pair``) only if the inputs change there, after which a backward Euler layer step
crosses the fast transient that the new inputs start. The step suggestion is part of the
pair's state, so at constant inputs the steps depend neither on how the caller groups samples
nor on the sample grid: every pair that enters its span at the same inputs takes the same
steps in its local drive angle (to rounding), which the stream records once and replays
(``advance_pair`` with ``single`` returns after each of them). A step whose Newton solve does
not converge is never accepted as it is: it is retried shorter (see ``advance_pair``).

At speed 0 nothing moves: the pressures relax to equilibrium, and the steps (then chosen in
seconds, ``S_STEP_TIME``) grow to MAX_REST_STEP_TIME, reaching past many samples.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import kernel as K
from igp_sim.core import trbdf2 as T
from igp_sim.core.bundles import Inputs, PairModel, Tolerance
from igp_sim.core.jit import jit

__all__ = ['FINAL', 'S_SIZE', 'advance_pair', 'area_kinks', 'layer_sample', 'sample_pair',
           'shift_pair', 'truncate_pair']

# --- layout of one pair's state vector ----------------------------------------------------------
# The state holds the pair's last step, from relative time S_START to S_END (s, relative to
# the caller's current sample time, which the caller moves with ``shift_pair``).
S_P1 = 0  # gauge pressure of V1 at the end of the step, Pa (NaN: no cell)
S_P2 = 1  # gauge pressure of V2, Pa
S_F1 = 2  # dp1/dt at the end of the step, Pa/s
S_F2 = 3
S_Q1 = 4  # p1 at the start of the step, Pa
S_Q2 = 5
S_G1 = 6  # dp1/dt at the start of the step, Pa/s
S_G2 = 7
S_START = 8  # start of the step, s (relative)
S_END = 9  # end of the step, s (relative)
S_STEP = 10  # suggested step, rad of drive angle
S_KIND = 11  # interpolant of the step: 0 none (a point), 1 linear, 2 cubic Hermite
S_TOPOLOGY = 12  # alive1 + 2 alive2 of the step, or TOPOLOGY_BORN / TOPOLOGY_NEW_INPUTS
S_FVALID = 13  # 1.0 if S_F1, S_F2 belong to the current inputs
S_STEP_TIME = 14  # suggested step at rest (speed 0), s
S_SIZE = 15

#: S_KIND: the step is a point (no cell to integrate up to an event): no interpolant.
KIND_POINT = 0.0
#: S_KIND: a backward Euler layer step, read by ``layer_sample`` (else linearly).
KIND_LINEAR = 1.0
#: S_KIND: a TR-BDF2 step, read on its cubic Hermite interpolant.
KIND_CUBIC = 2.0

#: S_TOPOLOGY after a cell was just born: the next step is a layer step.
TOPOLOGY_BORN = -1.0
#: S_TOPOLOGY after the inputs changed at the current sample (``truncate_pair``): the next
#: step is a layer step of at most INPUT_LAYER_TIME.
TOPOLOGY_NEW_INPUTS = -2.0

#: Bit of ``advance_pair``'s births: the pair has no cell and no event ahead (its end).
FINAL = 4


#: The backward Euler step across the fast layer after a birth or a topology switch, rad.
LAYER_STEP_ANGLE = 3e-3
#: The same after a change of the inputs (speed, port pressures), s: a far shorter step, as
#: the state is near its slow solution but for the pressure shift the new inputs cause
#: within microseconds (its first-order error grows with its length; the steps after it are
#: error-controlled).
INPUT_LAYER_TIME = 2e-6
#: First TR-BDF2 step after the layer step, rad of drive angle (the controller grows it).
FIRST_STEP_ANGLE = 1e-3
#: Smallest step suggestion, rad.
MIN_STEP_ANGLE = 1e-9
#: Shortest step the controller may take, s. A step that fails there is retried once with the
#: robust (layer) Newton solver; only if that fails too is it accepted and counted as a failure.
MIN_STEP_TIME = 1e-10
#: Longest step at rest (speed 0), s: the pressures relax to equilibrium, then nothing moves.
MAX_REST_STEP_TIME = 10.0
#: An event (birth, death, kink) this close to the current angle counts as reached, rad. At
#: near-zero speeds the relative times are huge (1e11 s at 1e-12 rad/s), and an event a
#: rounding error away would otherwise start a piece shorter than the resolution of t.
EVENT_REACHED = 1e-14
_GROW = 4.0
_SHRINK = 0.2
_SAFETY = 0.8

_jit.register(__name__)


@jit(inline=True)
def _topology_interval(mid: float, b1: float, d1: float, b2: float, d2: float
                       ) -> tuple[float, float]:
    """The event angles (births and deaths, rad) around ``mid``: the last one at or below it
    and the first one above it (+-inf where there is none); the topology is constant between.

    Parameters
    ----------
    mid : float
        Local drive angle inside the interval, rad.
    b1 : float
        V1's birth, rad.
    d1 : float
        V1's death, rad.
    b2 : float
        V2's birth, rad.
    d2 : float
        V2's death, rad.
    """
    lo = -math.inf
    hi = math.inf
    for e in (b1, d1, b2, d2):
        if e <= mid and e > lo:
            lo = e
        if e > mid and e < hi:
            hi = e
    return lo, hi


def area_kinks(c: np.ndarray, g_out1: np.ndarray, g_in1: np.ndarray, g_out2: np.ndarray,
               g_in2: np.ndarray) -> np.ndarray:
    """Angles (rad) where a groove flow area starts or stops being zero (sorted).

    The tables are interpolated linearly, so an area opens from (or closes to) zero with a
    kink at a table node; the solution is not smooth there (throttled on one side, sealed on
    the other), a step across it commits an error its estimate does not see in full, so
    ``advance_pair`` ends steps on these angles.
    """
    out = []
    for base, tables in ((K.C_GROOVE1, (g_out1, g_in1)), (K.C_GROOVE2, (g_out2, g_in2))):
        first, step = c[base], c[base + 1]
        for table in tables:
            if len(table) < 2 or step <= 0:
                continue
            zero = np.asarray(table) <= 0.0
            edges = np.flatnonzero(zero[:-1] != zero[1:])  # between node i and i + 1
            nodes = np.where(zero[edges], edges, edges + 1)  # the zero node of each edge
            out.extend(first + step * nodes)
    return np.unique(np.asarray(out, dtype=np.float64))


@jit(inline=True)
def _root(err: float) -> float:
    """About err^(1/3), the step-size controller's exponent for a local error of order h^3
    (one Newton step for the cube root from err^(1/4); within 15 % for err in [0.01, 60],
    which is all the clamped controller needs, and no pow).

    Parameters
    ----------
    err : float
        Error estimate in units of the tolerance (> 0).
    """
    y = math.sqrt(math.sqrt(err))
    return (2.0 * y + err / (y * y)) * (1.0 / 3.0)


@jit(inline=True)
def _floor(c: np.ndarray, p: float) -> float:
    """Hold the absolute pressure at the cavitation floor when free air is modelled.

    Parameters
    ----------
    c : numpy.ndarray
        The model's constant vector (``kernel.C_*``).
    p : float
        Gauge pressure, Pa.
    """
    if c[K.C_AIR_FRACTION] > 0.0:
        low = c[K.C_P_FLOOR] - c[K.C_P_ATM]
        if p < low:
            return low
    return p


@jit(inline=True)
def _accept(st: np.ndarray, h: float, z1: float, z2: float, e1: float, e2: float,
            kind: float) -> None:
    """Make the step of h s that ended in (z, e) the pair's last step.

    Parameters
    ----------
    st : numpy.ndarray
        The pair's state (layout ``S_*``), updated.
    h : float
        Length of the step, s.
    z1 : float
        V1's pressure at its end, Pa.
    z2 : float
        V2's pressure at its end, Pa.
    e1 : float
        dp1/dt at its end, Pa/s.
    e2 : float
        dp2/dt at its end, Pa/s.
    kind : float
        Its interpolant (``KIND_*``).
    """
    st[S_Q1] = st[S_P1]
    st[S_Q2] = st[S_P2]
    st[S_G1] = st[S_F1]
    st[S_G2] = st[S_F2]
    st[S_START] = st[S_END]
    st[S_END] += h
    st[S_P1] = z1 if not math.isnan(st[S_P1]) else math.nan
    st[S_P2] = z2 if not math.isnan(st[S_P2]) else math.nan
    st[S_F1] = e1
    st[S_F2] = e2
    st[S_KIND] = kind


@jit
def advance_pair(model: PairModel, st: np.ndarray, local: float, inputs: Inputs,
                 tolerance: Tolerance, land: bool, single: bool) -> tuple[int, int]:
    """Step one tooth pair until its last step ends at or after the current sample (relative
    time 0).

    A cell that comes into existence is born at the outlet pressure turning forward (at the
    inlet pressure turning backward); a cell outside its life is NaN. Steps end on the angles
    ``model.kinks``. Local error per step <= rtol (|p| + p_ref) (Pa); steps <= max_step_angle
    (rad), at omega = 0 <= MAX_REST_STEP_TIME (s). A step whose Newton solve does not converge
    is rejected and retried shorter, like one whose error is too large. Returns (births,
    failures): bit 0/1 of births set if V1/V2 was born, bit 2 (``FINAL``) if the pair has no
    cell and none ahead (its last state: a point at the sample), and the number of steps
    accepted without Newton convergence (only possible at the shortest step, MIN_STEP_TIME,
    after the robust retry).

    The compiled callers pass ``land`` and ``single`` as run-time bools (not literals): numba
    compiles a version of this function for every combination of literal flags it is given.

    Parameters
    ----------
    model : PairModel
        The pair's model.
    st : numpy.ndarray
        The pair's state (layout ``S_*``), updated.
    local : float
        The pair's local drive angle at the current sample, rad.
    inputs : Inputs
        Speed and port pressures in force.
    tolerance : Tolerance
        Error tolerance and longest step.
    land : bool
        No step reaches past the sample (``truncate_pair``'s redo).
    single : bool
        Return after one change of the state (an accepted step, or a piece with no cell),
        even if that ends before the sample (the stream records a pair's steps so).
    """
    c = model.c
    omega = inputs.omega
    p_in = inputs.p_in
    p_out = inputs.p_out
    rtol = tolerance.rtol
    p_ref = tolerance.p_ref
    max_step_angle = tolerance.max_step_angle
    b1 = c[K.C_BIRTH1]
    d1 = c[K.C_DEATH1]
    b2 = c[K.C_BIRTH2]
    d2 = c[K.C_DEATH2]
    born = p_out if omega >= 0.0 else p_in
    speed = abs(omega)
    inv_speed = 1.0 / speed if speed > 0.0 else 0.0
    max_step = max_step_angle * inv_speed
    births = 0
    failures = 0
    h_try = math.inf
    while st[S_END] < 0.0:
        t = st[S_END]
        phi = local + omega * t
        # time to the next event in the direction of travel; the topology up to there
        to_event = math.inf
        if omega != 0.0:
            inv = 1.0 / omega
            for e in (b1, d1, b2, d2):
                te = (e - phi) * inv
                if te > 1e-15 and te < to_event and abs(e - phi) > EVENT_REACHED:
                    to_event = te
        if land and -t < to_event:
            to_event = -t
        mid = phi + 0.5 * omega * min(to_event, 1.0)
        alive1 = b1 <= mid <= d1
        alive2 = b2 <= mid <= d2
        lo, hi = _topology_interval(mid, b1, d1, b2, d2)
        topology = (1.0 if alive1 else 0.0) + (2.0 if alive2 else 0.0)
        if not alive1:
            st[S_P1] = math.nan
        elif math.isnan(st[S_P1]):
            st[S_P1] = born
            births |= 1
            st[S_TOPOLOGY] = TOPOLOGY_BORN
        if not alive2:
            st[S_P2] = math.nan
        elif math.isnan(st[S_P2]):
            st[S_P2] = born
            births |= 2
            st[S_TOPOLOGY] = TOPOLOGY_BORN
        if not (alive1 or alive2):  # nothing to integrate up to the next event
            st[S_Q1] = st[S_Q2] = math.nan
            st[S_START] = t
            st[S_END] = t + to_event if to_event < math.inf else 0.0
            st[S_KIND] = KIND_POINT
            st[S_TOPOLOGY] = 0.0
            if to_event == math.inf:
                births |= FINAL
            if single:
                break
            continue
        y1 = st[S_P1] if alive1 else 0.0
        y2 = st[S_P2] if alive2 else 0.0
        tol1 = rtol * (abs(y1) + p_ref)
        tol2 = rtol * (abs(y2) + p_ref)
        if st[S_TOPOLOGY] != topology:
            # a birth or a switch of flow paths: a fast layer, crossed by one backward Euler
            # step, then TR-BDF2 steps for the controller to grow. The step is free of the
            # sample grid (so every pair takes the same steps in its local angle); a sample
            # inside it is read from a backward Euler step to the sample (``layer_sample``),
            # not interpolated across the layer. After new inputs (a step of microseconds)
            # the step ends on the sample if that comes first.
            if st[S_TOPOLOGY] == TOPOLOGY_NEW_INPUTS:
                h = min(to_event, INPUT_LAYER_TIME)
            else:
                h = min(to_event, LAYER_STEP_ANGLE * inv_speed) if speed > 0.0 else -t
            if 0.0 < -t < h and st[S_TOPOLOGY] == TOPOLOGY_NEW_INPUTS:
                h = -t
            while True:
                z1, z2, e1, e2, ok = T.euler_step(model, phi, h, inputs, y1, y2, alive1,
                                                  alive2, lo, hi, tol1, tol2)
                if ok or h <= MIN_STEP_TIME:
                    break
                h *= _SHRINK
            if not ok:
                failures += 1
            _accept(st, h, _floor(c, z1), _floor(c, z2), e1, e2, KIND_LINEAR)
            st[S_STEP] = min(FIRST_STEP_ANGLE, max_step_angle)
            st[S_STEP_TIME] = h
            st[S_TOPOLOGY] = topology
            st[S_FVALID] = 1.0
            if single:
                break
            continue
        if st[S_FVALID] == 1.0:
            f1 = st[S_F1]
            f2 = st[S_F2]
        else:
            f1, f2, _, _, _, _ = K.pressure_rates(c, T.inside(phi, lo, hi), y1, y2, omega,
                                                  p_in, p_out, alive1, alive2, model.g_out1,
                                                  model.g_in1, model.g_out2, model.g_in2)
            st[S_F1] = f1
            st[S_F2] = f2
            st[S_FVALID] = 1.0
        # TR-BDF2 steps across this piece (up to the event or the next kink of a flow area,
        # or past the sample)
        to_end = to_event
        if omega != 0.0:
            for e in model.kinks:
                te = (e - phi) * inv
                if te > 1e-15 and te < to_end and abs(e - phi) > EVENT_REACHED:
                    to_end = te
        piece_end = t + to_end
        while True:
            left = piece_end - t
            # the suggestion, spread evenly over the rest of the way to an event
            if speed > 0.0:
                suggest = max(st[S_STEP], MIN_STEP_ANGLE) * inv_speed
                h = min(suggest, h_try, max_step)
            else:
                suggest = max(st[S_STEP_TIME], MIN_STEP_TIME)
                h = min(suggest, h_try, MAX_REST_STEP_TIME)
            if h >= left:
                h = left
            elif left < 4.0 * h:  # the last few steps to the end of the piece: equal ones
                h = left / math.ceil(left / h)
            z1, z2, e1, e2, err, ok = T.trbdf2_step(model, local + omega * t, h, inputs, y1,
                                                    y2, f1, f2, alive1, alive2, lo, hi, tol1,
                                                    tol2)
            if (not ok or err > 1.0) and h > MIN_STEP_TIME:
                h_try = h * (_SHRINK if not ok else max(_SHRINK, _SAFETY / _root(err)))
                if speed > 0.0:
                    st[S_STEP] = h_try * speed
                else:
                    st[S_STEP_TIME] = h_try
                continue
            if not ok:
                # the shortest step still fails: once more with the robust solver of the
                # layer step (backward Euler, more iterations and halvings)
                z1, z2, e1, e2, ok = T.euler_step(model, local + omega * t, h, inputs, y1,
                                                  y2, alive1, alive2, lo, hi, tol1, tol2)
                err = 1.0
                if not ok:
                    failures += 1
            fac = _GROW if err <= 0.0 else min(_GROW, max(_SHRINK, _SAFETY / _root(err)))
            if h_try < math.inf:  # just rejected: no growth (fewer rejections in a row)
                fac = min(fac, 1.0)
            # a step shortened to land on an event says nothing against the suggestion
            if speed > 0.0:
                grown = h * fac * speed
                if fac >= 1.0 and h < suggest:
                    grown = max(grown, st[S_STEP])
                st[S_STEP] = min(grown, max_step_angle)
            else:
                grown = h * fac
                if fac >= 1.0 and h < suggest:
                    grown = max(grown, st[S_STEP_TIME])
                st[S_STEP_TIME] = min(grown, MAX_REST_STEP_TIME)
            h_try = math.inf
            y1 = _floor(c, z1)
            y2 = _floor(c, z2)
            f1 = e1
            f2 = e2
            _accept(st, h, y1, y2, e1, e2, KIND_CUBIC)
            t = st[S_END]
            if t >= 0.0 or h >= left or single:
                break
            if not alive1:
                y1 = 0.0
            if not alive2:
                y2 = 0.0
            tol1 = rtol * (abs(y1) + p_ref)
            tol2 = rtol * (abs(y2) + p_ref)
        if single:
            break
    return births, failures


@jit
def layer_sample(model: PairModel, st: np.ndarray, local: float, inputs: Inputs,
                 tolerance: Tolerance) -> tuple[float, float, bool]:
    """(p1, p2, ok) at the current sample inside a layer step (``S_KIND`` linear, relative
    time S_START < 0 < S_END, speed omega != 0): the backward Euler step of the layer from its
    start to the sample, as the layer step itself is taken (the same stage angle guard,
    tolerances and solver), so a sample inside the fast layer sees the state across it rather
    than a line from the state before it. Nothing in ``st`` changes. ok is False if the solve
    did not converge (then read ``sample_pair``).

    Parameters
    ----------
    model : PairModel
        The pair's model.
    st : numpy.ndarray
        The pair's state (layout ``S_*``), read only.
    local : float
        The pair's local drive angle at the current sample, rad.
    inputs : Inputs
        Speed and port pressures of the step.
    tolerance : Tolerance
        Error tolerance (its ``rtol`` and ``p_ref``).
    """
    c = model.c
    omega = inputs.omega
    rtol = tolerance.rtol
    p_ref = tolerance.p_ref
    t = st[S_START]
    topology = int(st[S_TOPOLOGY])
    alive1 = (topology & 1) != 0
    alive2 = (topology & 2) != 0
    phi = local + omega * t
    mid = local + omega * (0.5 * (t + st[S_END]))  # inside the step: its topology interval
    lo, hi = _topology_interval(mid, c[K.C_BIRTH1], c[K.C_DEATH1], c[K.C_BIRTH2],
                                c[K.C_DEATH2])
    y1 = st[S_Q1] if alive1 else 0.0
    y2 = st[S_Q2] if alive2 else 0.0
    tol1 = rtol * (abs(y1) + p_ref)
    tol2 = rtol * (abs(y2) + p_ref)
    z1, z2, _, _, ok = T.euler_step(model, phi, -t, inputs, y1, y2, alive1, alive2, lo, hi,
                                    tol1, tol2)
    return (_floor(c, z1) if alive1 else math.nan, _floor(c, z2) if alive2 else math.nan, ok)


@jit(inline=True)
def shift_pair(st: np.ndarray, dt: float) -> None:
    """Move the caller's current sample dt s on: the relative times of the state drop.

    Parameters
    ----------
    st : numpy.ndarray
        The pair's state (layout ``S_*``), updated.
    dt : float
        Time from the old current sample to the new one, s.
    """
    st[S_START] -= dt
    st[S_END] -= dt


@jit(inline=True)
def sample_pair(st: np.ndarray) -> tuple[float, float]:
    """(p1, p2) at the current sample (relative time 0, inside the last step), Pa.

    Parameters
    ----------
    st : numpy.ndarray
        The pair's state (layout ``S_*``), read only.
    """
    a = st[S_START]
    b = st[S_END]
    if st[S_KIND] == KIND_POINT or b - a <= 0.0 or b <= 0.0:
        return st[S_P1], st[S_P2]
    h = b - a
    s = -a / h
    if st[S_KIND] == KIND_LINEAR:
        return (st[S_Q1] + s * (st[S_P1] - st[S_Q1]), st[S_Q2] + s * (st[S_P2] - st[S_Q2]))
    # cubic Hermite on (y0, f0) at a and (y1, f1) at b
    s2 = s * s
    s3 = s2 * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = (s3 - 2.0 * s2 + s) * h
    h01 = 3.0 * s2 - 2.0 * s3
    h11 = (s3 - s2) * h
    return (h00 * st[S_Q1] + h10 * st[S_G1] + h01 * st[S_P1] + h11 * st[S_F1],
            h00 * st[S_Q2] + h10 * st[S_G2] + h01 * st[S_P2] + h11 * st[S_F2])


@jit
def truncate_pair(model: PairModel, st: np.ndarray, local: float, inputs: Inputs,
                  tolerance: Tolerance) -> int:
    """Cut the last step back to the current sample (relative time 0), because the inputs
    change there: redo it from its start with the inputs it was taken with (the old ones),
    error-controlled and landing on the sample (``advance_pair`` with ``land``), so a redo
    whose Newton solve fails is retried shorter rather than accepted. Then mark the pair for
    a layer step (``TOPOLOGY_NEW_INPUTS``): new inputs put the state off its slow solution (a
    new speed or port pressure moves the quasi-static pressure within microseconds), which
    the cubic interpolant of a long TR-BDF2 step from there would overshoot. Returns the
    number of steps accepted without Newton convergence.

    Parameters
    ----------
    model : PairModel
        The pair's model.
    st : numpy.ndarray
        The pair's state (layout ``S_*``), updated.
    local : float
        The pair's local drive angle at the current sample, rad.
    inputs : Inputs
        The inputs the last step was taken with (the old ones).
    tolerance : Tolerance
        Error tolerance and longest step.
    """
    failures = 0
    if st[S_END] > 0.0:
        if st[S_KIND] == KIND_POINT or st[S_START] >= 0.0:
            # no cell to integrate up to an event computed with the old speed: recompute
            st[S_START] = min(st[S_START], 0.0)
            st[S_END] = 0.0
        else:
            st[S_P1] = st[S_Q1]
            st[S_P2] = st[S_Q2]
            st[S_F1] = st[S_G1]
            st[S_F2] = st[S_G2]
            st[S_END] = st[S_START]
            st[S_FVALID] = 1.0
            if st[S_KIND] == KIND_LINEAR:  # it was the layer step: redo that
                st[S_TOPOLOGY] = TOPOLOGY_BORN
            st[S_KIND] = KIND_POINT
            # land, not single: as run-time bools (see advance_pair)
            _, failures = advance_pair(model, st, local, inputs, tolerance, failures == 0,
                                       failures != 0)
    st[S_TOPOLOGY] = TOPOLOGY_NEW_INPUTS
    st[S_FVALID] = 0.0
    return failures
