"""A guard on a stream's output rows: hold the last finite pressure of an existing cell.

``hold_nonfinite`` goes over rows as ``PressureStream.advance_rows`` writes them (pressure rows
N x 4 ``t, angle, p1, p2``, volume rows N x 5 ``t, angle, V1, V2, V``) and replaces a
non-finite p1/p2 of a cell that exists (finite volume) by the last finite value, so that a
solver failure never reaches a consumer as NaN or inf where a pressure must be. Compiled, with
a numpy twin giving the same bytes without numba.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core import jit as _jit
from igp_sim.core.jit import ENABLED, jit

_jit.register(__name__)


@jit
def hold_nonfinite(p_rows: np.ndarray, v_rows: np.ndarray, last_good: np.ndarray,
                   fallback: float) -> int:
    """Hold the last finite p1/p2 (``last_good``, updated; ``fallback`` Pa if none) where a
    cell exists (finite volume) but its pressure is not finite; the number of values held.

    Parameters
    ----------
    p_rows : numpy.ndarray
        Pressure rows (N x 4: t, angle, p1, p2), p1, p2 updated.
    v_rows : numpy.ndarray
        Volume rows (N x 5: t, angle, V1, V2, V), read.
    last_good : numpy.ndarray
        The last finite p1, p2 (2; NaN: none yet), updated.
    fallback : float
        Pressure held when there is no finite one yet, Pa.
    """
    held = 0
    for c in range(2):
        last = last_good[c]
        for i in range(p_rows.shape[0]):
            p = p_rows[i, 2 + c]
            if math.isfinite(p):
                last = p
            elif math.isfinite(v_rows[i, 2 + c]):
                if not math.isfinite(last):
                    last = fallback
                p_rows[i, 2 + c] = last
                held += 1
        last_good[c] = last
    return held


if not ENABLED:  # without numba: the same numbers from numpy, not a Python loop per sample
    def hold_nonfinite(p_rows: np.ndarray, v_rows: np.ndarray,  # noqa: F811
                       last_good: np.ndarray, fallback: float) -> int:
        """Hold the last finite p1/p2 where a cell exists but its pressure is not finite."""
        held = 0
        for c in range(2):
            p = p_rows[:, 2 + c]
            finite = np.isfinite(p)
            bad = ~finite & np.isfinite(v_rows[:, 2 + c])
            last = last_good[c]
            if bad.any():
                for i in np.flatnonzero(bad | finite):
                    if finite[i]:
                        last = p[i]
                    else:
                        if not math.isfinite(last):
                            last = fallback
                        p[i] = last
                        held += 1
            elif finite.any():
                last = p[finite][-1]
            last_good[c] = last
        return held
