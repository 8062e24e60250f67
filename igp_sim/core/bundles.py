"""The named bundles a tooth pair's compiled stepper takes: its model, the inputs, the tolerance.

numba compiles a ``typing.NamedTuple`` of arrays and floats as a tuple (its fields read by
name, no allocation), so a compiled function takes a few such bundles instead of runs of
positional arrays; the plain Python fallback (``IGP_SIM_NO_JIT=1``) reads them the same way.
The stream's own bundles (its model table, slots and timing) are in ``stream_layout``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from igp_sim.core import jit as _jit

__all__ = ['Inputs', 'PairModel', 'Tolerance']

_jit.register(__name__)


class Inputs(NamedTuple):
    """The inputs in force: constant over a step, and changed only at a sample."""

    #: Drive speed, rad/s (0 at rest; > 0 forward, < 0 backward).
    omega: float
    #: Inlet (suction) port pressure, Pa gauge.
    p_in: float
    #: Outlet (delivery) port pressure, Pa gauge.
    p_out: float


class Tolerance(NamedTuple):
    """How closely a pair's steps follow the solution, and how long they may be."""

    #: Local error per step, relative to |p| + ``p_ref`` of the cell.
    rtol: float
    #: Pressure scale of the error tolerance, Pa (``stream.P_SCALE``).
    p_ref: float
    #: Longest step, rad of drive angle (``stream.MAX_STEP_ANGLE``).
    max_step_angle: float


class PairModel(NamedTuple):
    """One tooth pair's model as the compiled kernels read it (``PressureModel`` built it).

    The groove tables are sampled on uniform grids of local drive angle given in ``c``
    (``kernel.C_GROOVE1`` for V1's, ``kernel.C_GROOVE2`` for V2's); the outlet and inlet table
    of a cell share its grid.
    """

    #: The constant vector, layout ``kernel.C_*`` (float64, ``kernel.C_SIZE``).
    c: np.ndarray
    #: Groove flow area from V1 to the outlet port, m^2, per grid node.
    g_out1: np.ndarray
    #: Groove flow area from V1 to the inlet port, m^2.
    g_in1: np.ndarray
    #: Groove flow area from V2 to the outlet port, m^2.
    g_out2: np.ndarray
    #: Groove flow area from V2 to the inlet port, m^2.
    g_in2: np.ndarray
    #: Angles where a groove flow area starts or stops being zero, rad, sorted
    #: (``stepping.area_kinks``): steps end on them.
    kinks: np.ndarray
