"""One tooth pair over its whole life with the compiled integrator, at constant inputs.

At constant speed and port pressures every tooth pair repeats pair 0 turned by k mesh periods
(its cells are born at the outlet pressure, whatever the pairs before them did), so the
pump's steady state is one pair's life: the per-cycle peaks of ``PressureStream`` are those of
this life from the first cycle on (checked in ``test/test_study_metrics.py``). Unlike the
stream, which reports only the most recently born cell of each kind, this gives each cell over
its whole life (as ``igp-sim simulate`` does), including the part after the next pair's cell
of the same kind is born: needed for the losses of all passages and for the minimum.

The steps are ``stepping.advance_pair``'s, the same TR-BDF2 steps the stream takes (same
tolerance, free of the grid they are read on), read on a uniform grid of drive angle by their
cubic Hermite interpolant, or inside the layer step of a birth or a switch by that step taken
to the point (``stepping.layer_sample``), as the stream reads its samples.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core import stepping as S
from igp_sim.core.bundles import Inputs, PairModel, Tolerance
from igp_sim.core.jit import jit
from igp_sim.core.pressure import PressureModel
from igp_sim.core.stream_layout import TOLERANCE

__all__ = ['pair_life', 'LIFE_POINTS']

_jit.register(__name__)

#: Samples of drive angle over a pair's life (first birth to last death).
LIFE_POINTS = 2001


@jit
def _life(model: PairModel, phi: np.ndarray, inputs: Inputs, tolerance: Tolerance,
          st: np.ndarray, out: np.ndarray) -> int:
    """p1, p2 (Pa; NaN where the cell does not exist) at the local drive angles ``phi`` into
    ``out``; returns the number of steps accepted without Newton convergence.

    Parameters
    ----------
    model : PairModel
        The pair's model.
    phi : numpy.ndarray
        Local drive angles, rad, increasing, phi[0] = the pair's first birth.
    inputs : Inputs
        Speed (> 0) and port pressures.
    tolerance : Tolerance
        Error tolerance and longest step.
    st : numpy.ndarray
        The pair's state (length ``stepping.S_SIZE``), overwritten.
    out : numpy.ndarray
        p1, p2 at ``phi`` (2 x len(phi)), written.
    """
    omega = inputs.omega
    st[:] = 0.0
    st[S.S_P1] = st[S.S_P2] = st[S.S_Q1] = st[S.S_Q2] = math.nan
    failures = 0
    for j in range(phi.shape[0]):
        if j > 0:
            S.shift_pair(st, (phi[j] - phi[j - 1]) / omega)
        _, fail = S.advance_pair(model, st, phi[j], inputs, tolerance, j < 0, j < 0)
        failures += fail
        ok = False
        if st[S.S_KIND] == S.KIND_LINEAR and st[S.S_START] < 0.0 < st[S.S_END]:
            q1, q2, ok = S.layer_sample(model, st, phi[j], inputs, tolerance)
        if not ok:
            q1, q2 = S.sample_pair(st)
        out[0, j] = q1
        out[1, j] = q2
    return failures


def pair_life(model: PressureModel, points: int = LIFE_POINTS,
              angles: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """(phi rad, p1 Pa, p2 Pa, failed steps) of one pair over its life at the model's speed
    and port pressures (speed must be > 0), at ``points`` angles spread over the life or at
    the increasing local drive angles ``angles`` (rad, the first one the first birth). A cell
    outside its life is NaN.
    """
    prm = model.params
    omega = float(prm.speed)
    if not omega > 0.0:
        raise ValueError(f'speed must be positive for a steady-state cycle, got {omega!r} rad/s')
    lo, hi = model.span
    phi = np.linspace(lo, hi, points) if angles is None else \
        np.ascontiguousarray(angles, dtype=np.float64)
    points = len(phi)
    kinks = S.area_kinks(model.constants, *model.tables)
    out = np.empty((2, points))
    failures = _life(PairModel(model.constants, *model.tables, kinks), phi,
                     Inputs(omega, float(prm.inlet_pressure), float(prm.outlet_pressure)),
                     TOLERANCE, np.zeros(S.S_SIZE), out)
    (b1, d1), (b2, d2) = model.life1, model.life2
    p1 = np.where((phi >= b1) & (phi <= d1), out[0], np.nan)
    p2 = np.where((phi >= b2) & (phi <= d2), out[1], np.nan)
    return phi, p1, p2, int(failures)
