"""Compiled filling of pump_node's message buffers (no ROS, no per-sample Python).

``fill_rows`` copies the stream's 7 x n output (t, angle, p1, p2, V1, V2, V) into the pressure
(N x 4) and volume (N x 5) rows of a message and sets t = k / sample_rate exactly (one
correctly rounded division per sample, as ``np.arange(first, first + n) / rate``).
``hold_nonfinite`` replaces a non-finite pressure of an existing cell by the last finite one.
"""

from __future__ import annotations

import math

import numpy as np

from igp_sim.core.jit import ENABLED, jit


@jit
def fill_rows(out: np.ndarray, first: int, offset: int, rate: float, p_rows: np.ndarray,
              v_rows: np.ndarray) -> None:
    """Rows ``offset ..`` of the message from ``out`` (7 x n); sample index ``first + row``."""
    for j in range(out.shape[1]):
        i = offset + j
        t = (first + i) / rate
        p_rows[i, 0] = t
        v_rows[i, 0] = t
        p_rows[i, 1] = out[1, j]
        v_rows[i, 1] = out[1, j]
        p_rows[i, 2] = out[2, j]
        p_rows[i, 3] = out[3, j]
        v_rows[i, 2] = out[4, j]
        v_rows[i, 3] = out[5, j]
        v_rows[i, 4] = out[6, j]


@jit
def hold_nonfinite(p_rows: np.ndarray, v_rows: np.ndarray, last_good: np.ndarray,
                   fallback: float) -> int:
    """Hold the last finite p1/p2 (``last_good``, updated; ``fallback`` Pa if none) where a
    cell exists (finite volume) but its pressure is not finite; the number of values held.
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
    def fill_rows(out: np.ndarray, first: int, offset: int, rate: float,  # noqa: F811
                  p_rows: np.ndarray, v_rows: np.ndarray) -> None:
        """Rows ``offset ..`` of the message from ``out`` (7 x n); sample ``first + row``."""
        end = offset + out.shape[1]
        t = np.arange(first + offset, first + end) / rate
        p_rows[offset:end, 0] = v_rows[offset:end, 0] = t
        p_rows[offset:end, 1:4] = out[1:4].T
        v_rows[offset:end, 1] = out[1]
        v_rows[offset:end, 2:5] = out[4:7].T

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
