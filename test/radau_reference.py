"""The independent reference of the stream integrator: scipy Radau on the same equations.

``reference_run`` solves the stream's problem (``kernel.pressure_rates``) with scipy's
``solve_ivp`` Radau, rtol 1e-10 by default, analytic Jacobian, for every tooth pair over its
life, restarted at every speed change and every birth or death, and read at the sample times
(dense output); it follows the stream's conventions (cells born at the outlet pressure, each
channel from the most recently born cell, warm start at the first speed). ``cycle_reference``
is ``cycle.simulate_cycle`` (Radau over one pair's life at constant inputs). Both are kept on
disk between runs by ``reference_cache`` (keyed by this module's source and what it imports:
the stream is not among them). A run is a list of segments ``(samples, speed rad/s, inlet Pa,
outlet Pa)``: ``constant``, ``ramp``, ``alternating``. Used by the tests and by
``benchmarks/integrator.py``; ``stream_check`` compares the stream with these.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
from reference_cache import cached, model_key
from scipy.integrate import solve_ivp

from igp_sim.core import kernel
from igp_sim.core.cycle import simulate_cycle
from igp_sim.core.pressure import PressureModel

RPM = 2 * math.pi / 60  # rad/s per rpm
SAMPLE_RATE = 20_000.0
CHUNK = 200
#: Angle guard of the reference at topology switches, rad (as ``stepping.EVENT_GUARD``).
GUARD = 1e-12

Segment = tuple[int, float, float, float]  # samples, speed rad/s, p_in Pa, p_out Pa


# --- runs ------------------------------------------------------------------------------------
def constant(rpm: float, seconds: float, chunk: int = CHUNK, p_in: float = 0.0,
             p_out: float = 1e7) -> list[Segment]:
    """Segments of ``chunk`` samples at constant speed for ``seconds`` (plus sample 0)."""
    n = int(round(seconds * SAMPLE_RATE)) + 1
    return [(min(chunk, n - i), rpm * RPM, p_in, p_out) for i in range(0, n, chunk)]


def ramp(rpm0: float, rpm1: float, seconds: float, chunk: int = 20, p_in: float = 0.0,
         p_out: float = 1e7) -> list[Segment]:
    """A linear speed ramp, the speed stepped every ``chunk`` samples."""
    n = int(round(seconds * SAMPLE_RATE)) + 1
    starts = range(0, n, chunk)
    return [(min(chunk, n - i), (rpm0 + (rpm1 - rpm0) * i / max(n - 1, 1)) * RPM, p_in, p_out)
            for i in starts]


def alternating(samples: int) -> list[Segment]:
    """Speed 100/200 rad/s alternating every 2 samples, outlet 10/20 MPa every 40 samples."""
    segments = [(1, 100.0, 0.0, 1e7)]
    for i in range(samples // 2):
        segments.append((2, 100.0 if i % 2 == 0 else 200.0, 0.0,
                         1e7 if (i // 20) % 2 == 0 else 2e7))
    return segments


# --- the reference -----------------------------------------------------------------------
def angles(segments: Sequence[Segment], sample_rate: float) -> np.ndarray:
    """Unwrapped drive angle of every sample, accumulated exactly as the stream does."""
    dt = 1.0 / sample_rate
    phi = 0.0
    out = []
    for n, w, _, _ in segments:
        for _ in range(n):
            if out:
                phi = phi + w * dt
            out.append(phi)
    return np.array(out)


def reference_run(model: PressureModel, segments: Sequence[Segment],
                  sample_rate: float = SAMPLE_RATE, rtol: float = 1e-10, atol: float = 1e-3,
                  cache: bool = True) -> tuple[dict[str, np.ndarray], float]:
    """Radau solution of the stream's problem (forward rotation): the samples ``t``, ``phi``,
    ``p1``, ``p2`` and the CPU time the solution took, s (read from the cache when ``cache``
    and it was computed before: then the CPU time of that computation)."""
    def compute() -> dict[str, np.ndarray]:
        values, cpu = _reference_run(model, segments, sample_rate, rtol, atol)
        return {**values, 'cpu': np.array(cpu)}

    arguments = (model_key(model), tuple(map(tuple, segments)), sample_rate, rtol, atol)
    out = cached(__name__, 'reference_run', arguments, compute) if cache else compute()
    return {k: v for k, v in out.items() if k != 'cpu'}, float(out['cpu'])


def _reference_run(model: PressureModel, segments: Sequence[Segment], sample_rate: float,
                   rtol: float, atol: float) -> tuple[dict[str, np.ndarray], float]:
    """``reference_run`` computed."""
    cpu = time.process_time()
    dt = 1.0 / sample_rate
    phi = angles(segments, sample_rate)
    n_total = len(phi)
    t = np.arange(n_total) * dt
    # piecewise-constant inputs: segment j covers the intervals ending at samples idx[j]..
    bounds, inputs = [], []
    k = 0
    for n, w, p_in, p_out in segments:
        lo = max(k - 1, 0) if k else 0
        bounds.append((lo, k + n - 1))
        inputs.append((w, p_in, p_out))
        k += n
    period = model.geometry.mesh_period
    (b1, d1), (b2, d2) = model.life1, model.life2
    span0, span1 = model.span
    events = sorted({b1, d1, b2, d2})
    first_w, first_in, first_out = inputs[0]
    k_lo = math.floor((phi[0] - span1) / period) + 1
    k_hi = math.floor((phi[-1] - span0) / period)
    p = {1: np.full(n_total, np.nan), 2: np.full(n_total, np.nan)}
    owner = {1: np.full(n_total, -10**9), 2: np.full(n_total, -10**9)}
    for pair in range(k_lo, k_hi + 1):
        # the pair's path: (t0, t1, local0, w, p_in, p_out) pieces of constant input
        path = []
        local_start = phi[0] - pair * period
        if local_start > span0:  # alive at the start: warm start at the first speed
            t_entry = -(local_start - span0) / first_w
            path.append((t_entry, 0.0, span0, first_w, first_in, first_out))
        for (i0, i1), (w, p_in, p_out) in zip(bounds, inputs):
            if i1 > i0:
                path.append((t[i0], t[i1], phi[i0] - pair * period, w, p_in, p_out))
        values = _pair_reference(model, path, t, events, rtol, atol)
        for cell in (1, 2):
            birth, death = (b1, d1) if cell == 1 else (b2, d2)
            local = phi - pair * period
            alive = (local >= birth) & (local <= death) & ~np.isnan(values[cell])
            newer = alive & (pair > owner[cell])
            p[cell][newer] = values[cell][newer]
            owner[cell][newer] = pair
    cpu = time.process_time() - cpu
    return {'t': t, 'phi': phi, 'p1': p[1], 'p2': p[2]}, cpu


def _pair_reference(model: PressureModel, path: list, t: np.ndarray, events: list[float],
                    rtol: float, atol: float) -> dict[int, np.ndarray]:
    """One pair along ``path``; its pressures at the sample times t (NaN outside)."""
    c, tables = model.constants, model.tables
    (b1, d1), (b2, d2) = model.life1, model.life2
    out = {1: np.full(len(t), np.nan), 2: np.full(len(t), np.nan)}
    state = [math.nan, math.nan]
    for t0, t1, local0, w, p_in, p_out in path:
        # split at the events crossed inside the piece
        cuts = [t0]
        for e in events:
            te = t0 + (e - local0) / w
            if t0 < te < t1:
                cuts.append(te)
        cuts = sorted(cuts) + [t1]
        for ta, tb in zip(cuts[:-1], cuts[1:]):
            if tb <= ta:
                continue
            lo_phi = local0 + w * (ta - t0)
            hi_phi = local0 + w * (tb - t0)
            mid = 0.5 * (lo_phi + hi_phi)
            alive = (b1 <= mid <= d1, b2 <= mid <= d2)
            for i in range(2):
                if not alive[i]:
                    state[i] = math.nan
                elif math.isnan(state[i]):
                    state[i] = p_out
            if not any(alive):
                continue
            below = max([e for e in events if e <= mid], default=-math.inf)
            above = min([e for e in events if e > mid], default=math.inf)

            def angle(tt: float, _t0: float = t0, _l0: float = local0, _w: float = w,
                      _lo: float = below, _hi: float = above) -> float:
                return min(max(_l0 + _w * (tt - _t0), _lo + GUARD), _hi - GUARD)

            def rhs(tt, y, _a=alive, _w=w, _pi=p_in, _po=p_out):
                f1, f2, *_ = kernel.pressure_rates(c, angle(tt), y[0], y[1], _w, _pi, _po, _a[0],
                                              _a[1], *tables)
                return np.array([f1, f2])

            def jac(tt, y, _a=alive, _w=w, _pi=p_in, _po=p_out):
                _, _, j11, j12, j21, j22 = kernel.pressure_rates(c, angle(tt), y[0], y[1], _w, _pi,
                                                            _po, _a[0], _a[1], *tables)
                return np.array([[j11, j12], [j21, j22]])

            y0 = np.array([s if a else 0.0 for s, a in zip(state, alive)])
            sol = solve_ivp(rhs, (ta, tb), y0, method='Radau', jac=jac, rtol=rtol, atol=atol,
                            dense_output=True)
            if not sol.success:
                raise RuntimeError(f'Radau failed: {sol.message}')
            inside = (t >= ta) & (t <= tb)
            if inside.any():
                values = sol.sol(t[inside])
                for i in range(2):
                    if alive[i]:
                        out[i + 1][inside] = values[i]
            state = [sol.y[i, -1] if alive[i] else math.nan for i in range(2)]
    return out


def cycle_reference(model: PressureModel, speed: float, rtol: float = 1e-10,
                    atol: float = 1e-3, points: int = 40001) -> dict[str, np.ndarray]:
    """``phi``, ``p1`` and ``p2`` of ``simulate_cycle(model, speed, rtol=..., atol=...,
    points=...)`` at the model's port pressures (kept in the cache)."""
    def compute() -> dict[str, np.ndarray]:
        ref = simulate_cycle(model, speed=speed, rtol=rtol, atol=atol, points=points)
        return {'phi': ref.phi, 'p1': ref.p1, 'p2': ref.p2}

    return cached(__name__, 'cycle_reference', (model_key(model), speed, rtol, atol, points),
                  compute)


# --- reading runs --------------------------------------------------------------------------
def cycle_peaks(phi: np.ndarray, p: np.ndarray, birth: float, period: float
                ) -> dict[int, float]:
    """Peak of a channel per cycle (the pair it reports, forward rotation), complete cycles."""
    pair = np.floor((phi - birth) / period).astype(int)
    peaks = {}
    for k in np.unique(pair)[1:-1]:  # the first and the last cycle may be cut
        values = p[pair == k]
        if np.isfinite(values).any():
            peaks[int(k)] = float(np.nanmax(values))
    return peaks
